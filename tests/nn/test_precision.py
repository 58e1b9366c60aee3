"""bf16 autocast (etn.precision): float32 logits, equivariance kept, an agent that learns."""

import json

import numpy as np
import pytest
import torch

from etn.agents.agent import Agent
from etn.config import TrainConfig
from etn.models.config import ModelConfig
from etn.models.pick import EquivariantPick
from etn.models.place import EquivariantPlace
from etn.nn.equivariant import field_size
from etn.nn.unet import EquivariantUNet
from etn.precision import PRECISIONS, autocast, check_precision, float32_head


def test_unknown_precisions_are_refused_by_name():
    assert PRECISIONS == ("fp32", "bf16")
    with pytest.raises(ValueError, match="precision must be one of fp32, bf16, got 'fp16'"):
        check_precision("fp16")
    with pytest.raises(ValueError, match="precision must be one of fp32, bf16"):
        TrainConfig(task="block-insertion", data="d", out="o", precision="half")
    agent = Agent(pick=torch.nn.Conv2d(4, 1, 1), place=torch.nn.Conv2d(4, 36, 1))
    with pytest.raises(ValueError, match="precision must be one of"):
        agent.precision = "float16"
    assert agent.precision == "fp32"


def test_bf16_runs_the_convolutions_in_bfloat16_and_the_head_in_float32():
    conv, head = torch.nn.Conv2d(4, 8, 3, padding=1), torch.nn.Conv2d(8, 1, 1)
    x = torch.randn(1, 4, 16, 16)
    with autocast("cpu", "fp32"):
        assert conv(x).dtype == torch.float32
    with autocast("cpu", "bf16"):
        h = conv(x)
        assert h.dtype == torch.bfloat16
        out = float32_head(head, h)
        assert out.dtype == torch.float32
        assert torch.is_autocast_enabled("cpu")  # float32_head leaves the outer autocast on
    assert torch.equal(float32_head(head, h.float()), head(h.float()))  # outside autocast: head(x)


def _symmetry_error(conv, f):
    """max |rot90(filter) - rho_out(g) filter rho_in(g)^-1| for g = 90 degrees (C4): 0 when exact."""
    so, si = field_size(conv.out_kind, 4), field_size(conv.in_kind, 4)
    g = f.detach().float().reshape(so, conv.out_fields, si, conv.in_fields, *f.shape[-2:])  # component-major
    turned = torch.rot90(g, 1, dims=(-2, -1))
    rolled = torch.roll(g, (-1 if so > 1 else 0, -1 if si > 1 else 0), dims=(0, 2))
    return float((turned - rolled).abs().max())


@pytest.mark.parametrize("grad", [False, True])
def test_bf16_filters_are_exactly_symmetric(grad):
    """The expanded filters under bf16 autocast (acting: kept; training: built every call) are as
    exactly symmetric as the float32 ones: the symmetry of the network is broken only by the
    rounding of its activations (next test)."""
    torch.manual_seed(0)
    net = EquivariantUNet(n=4, in_channels=4, out_channels=1, widths=(2, 4, 4, 8, 8), padding="replicate")
    convs = [net.lift, net.enc[1].conv1, net.dec[3].skip, net.head]
    with torch.set_grad_enabled(grad), autocast("cpu", "bf16"):
        for conv in convs:
            f = conv.filter()
            assert f.dtype == torch.bfloat16 and f.requires_grad == grad
            assert _symmetry_error(conv, f) == 0.0
    broken = net.enc[1].conv1.filter().detach().clone()
    broken[0, 0, 0, 0] += 1.0  # negative control: one changed tap is seen
    assert _symmetry_error(net.enc[1].conv1, broken) > 0.5


@pytest.mark.parametrize("grad", [False, True])
def test_a_bf16_unet_is_close_to_fp32_and_equivariant_up_to_its_rounding(grad):
    """A rotated input rotates the output up to the rounding of the bfloat16 activations: the
    convolutions' float32 sums run in another order on a turned map, and a sum that lands near a
    rounding boundary can round to the neighbouring bfloat16 (one unit in the last place, 2^-8
    relative). So the error is no larger than bf16's own deviation from fp32 (measured on this
    net: 3.5e-3 of the scale at most; float32: 3e-7), and far below a wrong turn's."""
    torch.manual_seed(0)
    net = EquivariantUNet(n=4, in_channels=4, out_channels=1, widths=(2, 4, 4, 8, 8), padding="replicate")
    net.train(grad)
    x = torch.rand(1, 4, 64, 32)
    with torch.no_grad():
        ref = net(x)
    with torch.set_grad_enabled(grad), autocast("cpu", "bf16"):
        y = net(x)
        y_rot = net(torch.rot90(x, 1, dims=(-2, -1)))
    assert y.dtype == torch.float32
    y, y_rot = y.detach(), y_rot.detach()
    scale = float(ref.abs().max())
    deviation = float((y - ref).abs().max())
    assert deviation < 0.05 * scale  # bfloat16 keeps ~3 significant digits
    err = float((y_rot - torch.rot90(y, 1, dims=(-2, -1))).abs().max())
    assert err <= deviation and err < 1e-2 * scale, (err, deviation, scale)
    wrong = float((y_rot - torch.rot90(y, -1, dims=(-2, -1))).abs().max())
    assert wrong > 10 * max(err, 1e-6 * scale)  # a wrong turn is far off


def _tiny_agent():
    config = ModelConfig(group_order=4, unet_widths=(2, 2, 4, 4, 4), crop_size=16, n_rotations=8)
    return Agent(pick=EquivariantPick(config), place=EquivariantPlace(config))


def test_a_bf16_agent_learns_one_sample_and_acts_with_float32_maps():
    """bf16 training: gradients reach every network and the loss of one sample falls as in fp32."""
    obs = torch.rand(1, 4, 48, 32, generator=torch.Generator().manual_seed(0))  # not the global stream
    labels = {"pick_uv": torch.tensor([[20, 9]]), "place_uv": torch.tensor([[30, 22]]),
              "pick_bin": torch.tensor([0]), "place_bin": torch.tensor([3])}
    losses = {}
    for precision in PRECISIONS:
        torch.manual_seed(0)
        agent = _tiny_agent()
        agent.precision = precision
        # at lr 1e-2 one input in 40 diverged (fp32 as well); at 3e-3 all 40 fell to < 0.3x in 30 steps
        opt = torch.optim.Adam(agent.parameters(), lr=3e-3)
        curve = []
        for _ in range(30):
            with agent.autocast():
                loss, _ = agent.loss(obs, labels)
            opt.zero_grad()
            loss.backward()
            opt.step()
            curve.append(float(loss.detach()))
        losses[precision] = curve
        agent.eval()
        with agent.autocast():
            out = agent.act(obs)
        assert out["pick_logits"].dtype == torch.float32 and out["place_logits"].dtype == torch.float32
        assert out["pick_uv"] == (20, 9), precision
    fp32, bf16 = losses["fp32"], losses["bf16"]
    assert abs(bf16[0] - fp32[0]) < 0.02 * fp32[0]  # the same model, to bfloat16 rounding
    assert bf16[-1] < 0.5 * bf16[0] and fp32[-1] < 0.5 * fp32[0], (fp32, bf16)


def test_the_precision_is_saved_with_the_run_and_may_change_on_resume():
    config = TrainConfig(task="block-insertion", data="d", out="o", precision="bf16")
    again = TrainConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again.precision == "bf16"
    old = config.to_dict()
    del old["precision"]  # a run saved before the setting existed
    assert TrainConfig.from_dict(old).precision == "fp32"
    assert "precision" in TrainConfig.RESUMABLE_CHANGES


def test_the_bf16_agent_built_from_a_config_plans_through_the_policy(tmp_path):
    from etn.agents.registry import build_agent
    from etn.policy import Policy

    config = TrainConfig(task="block-insertion", data="d", out="o", precision="bf16")
    agent, coder = build_agent(config)
    assert agent.precision == "bf16"
    policy = Policy(agent, coder, device="cpu")
    rng = np.random.default_rng(0)
    obs = {"color": rng.integers(0, 255, (320, 160, 3), dtype=np.uint8),
           "depth": rng.uniform(0, 0.05, (320, 160)).astype(np.float32),
           "pixel_size": coder.pixel_size, "bounds": coder.bounds}
    plan = policy.plan(obs)
    assert plan["place_logits"].dtype == torch.float32 and np.isfinite(plan["action"]["pick"]).all()


def test_a_bad_precision_on_the_command_line_is_one_line():
    from typer.testing import CliRunner

    from etn.cli import app

    out = CliRunner().invoke(app, ["train", "block-insertion", "--data", "nowhere", "--out", "run",
                                   "--precision", "fp16"])
    assert out.exit_code != 0
    assert out.output.strip().splitlines() == ["error: precision must be one of fp32, bf16, got 'fp16'"], out.output
