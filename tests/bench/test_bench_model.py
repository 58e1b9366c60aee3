"""The model benchmark's plumbing: rows, ratios, memory, interleaving, errors and the table."""

import json
import math

import pytest
import torch
from rich.console import Console

import etn.agents.registry as registry
from etn.bench import model as bench
from etn.models.config import ModelConfig
from etn.models.registry import SIZES
from etn.models.place import EquivariantPlace
from etn.models.transporter import TransporterPick, TransporterPickRotated, TransporterPlace


@pytest.fixture(autouse=True, scope="module")
def _one_thread(one_thread):
    yield


def _tiny_models(name, size="lite", config=None):
    # Same roles and conventions as the real agents, a fraction of the cost.
    torch.manual_seed(0)
    spec = registry.AGENTS[name]
    pick = TransporterPickRotated((4, 8), n_angles=18) if spec.gripper else TransporterPick((4, 8))
    if spec.place == "equivariant":
        place = EquivariantPlace(ModelConfig(group_order=4, unet_widths=(1, 1, 1, 1, 1), crop_size=16))
    else:
        place = TransporterPlace((4, 8), crop_size=16)
    return {"pick": pick, "place": place}


def test_run_rows_ratios_and_initial_losses(monkeypatch):
    monkeypatch.setattr(registry, "build_networks", _tiny_models)
    rows = bench.run(
        sizes=("lite",), agents=("transporter", "equivariant-place"), device="cpu",
        repeats=1, warmup=0, batches=(1, 2), shape=(32, 32),
    )
    # size-major, then batch, then the agents side by side
    assert [(r["agent"], r["batch"]) for r in rows] == [
        ("transporter", 1), ("equivariant-place", 1), ("transporter", 2), ("equivariant-place", 2)
    ]
    hw = 32 * 32
    for r in rows:
        assert r["params"] > 0 and r["step_s"] > 0 and r["step_cpu_s"] >= 0 and r["train_mb"] >= 0
        assert r["repeats"] == 1 and r["shape"] == [32, 32]
        assert ("act_s" in r) == (r["batch"] == 1)
        if r["batch"] == 1:  # untrained: pick over H*W plus place over 36*H*W, both near-uniform
            assert abs(r["first_loss"] - math.log(hw) - math.log(36 * hw)) < 1.0
        else:
            assert r["first_loss"] is None
    by = {(r["agent"], r["batch"]): r for r in rows}
    assert by["transporter", 2]["vs_transporter"] == 1.0
    assert by["equivariant-place", 2]["vs_transporter"] == pytest.approx(
        by["equivariant-place", 2]["step_s"] / by["transporter", 2]["step_s"]
    )


def test_gripper_loss_and_act_use_all_angle_channels(monkeypatch):
    monkeypatch.setattr(registry, "build_networks", _tiny_models)
    agent = bench._Agent("transporter-gripper", "lite", torch.device("cpu"))
    obs = torch.randn(2, 4, 32, 32)
    labels = {"pick_uv": torch.tensor([[1, 2], [30, 31]]), "pick_bin": torch.tensor([0, 17]),
              "place_uv": torch.tensor([[5, 5], [9, 9]]), "place_bin": torch.tensor([3, 35])}
    # the agent's own loss: one softmax over 18*H*W pick cells plus one over 36*H*W place cells
    loss, _ = agent.agent.loss(obs, labels)
    assert abs(loss.item() - math.log(18 * 32 * 32) - math.log(36 * 32 * 32)) < 1.0
    agent.train_step(obs, labels)
    out = agent.act(obs[:1])
    assert 0 <= out["pick_bin"] < 18 and 0 <= out["place_bin"] < 36 and len(out["pick_uv"]) == 2
    assert bench._baseline("equivariant-gripper") == "transporter-gripper"


def test_real_agents_side_by_side_with_memory():
    rows = bench.run(
        sizes=("lite",), agents=("equivariant", "equivariant-c4"), device="cpu", repeats=2, warmup=0,
        batches=(1,), shape=(32, 32),
    )
    for r in rows:
        assert "error" not in r, r
        assert r["repeats"] == 2 and r["act_s"] > 0
        assert r["step_min_s"] <= r["step_s"] <= r["step_max_s"]
        assert r["params"] == sum(
            p.numel() for m in registry.build_networks(r["agent"], "lite").values() for p in m.parameters()
        )
        # Activations and gradients of a step take memory; the resident part is 12 bytes/param.
        assert r["step_mb"] > 0 and r["train_mb"] == pytest.approx(r["step_mb"] + 12 * r["params"] / 2**20)
    assert rows[1]["params"] < rows[0]["params"]  # C4 is smaller than C6 at equal field counts


def test_failing_agents_become_error_rows_and_the_table_renders(monkeypatch):
    monkeypatch.setattr(registry, "build_networks", _tiny_models)

    def broken(self, obs, labels):
        raise RuntimeError("out of memory (simulated)")

    monkeypatch.setattr(bench._Agent, "train_step", broken)
    (row,) = bench.run(sizes=("lite",), agents=("transporter",), device="cpu", repeats=1, warmup=0,
                       batches=(1,), shape=(32, 32))
    assert "out of memory" in row["error"] and row["act_s"] > 0 and row["vs_transporter"] is None
    ok = {"agent": "transporter", "size": "lite", "batch": 1, "device": "cpu", "params": 10, "step_s": 1.0,
          "step_cpu_s": 2.0, "repeats": 3, "step_mb": 4.0, "train_mb": 5.0, "first_loss": 25.0,
          "vs_transporter": 1.0, "act_s": 0.5, "act_mb": None, "shape": [320, 160]}
    console = Console(width=200, record=True)
    console.print(bench.table([ok, row]))
    text = console.export_text()
    assert "1.00x" in text and "5 MB" in text and "error: RuntimeError: out of memory" in text


def test_none_means_all_agents(monkeypatch):
    seen = []
    monkeypatch.setattr(bench, "_run", lambda sizes, agents, *a: seen.append((sizes, agents)) or [])
    assert bench.run(sizes=None, agents=None) == []
    assert seen == [(SIZES, bench.DEFAULT_AGENTS)]


def test_unknown_names_are_rejected():
    with pytest.raises(ValueError):
        bench.run(agents=("nope",))
    with pytest.raises(ValueError):
        bench.run(sizes=("huge",))


def test_the_command_ends_with_the_equivariant_over_transporter_ratios(monkeypatch, tmp_path):
    from typer.testing import CliRunner

    from etn.cli import app

    monkeypatch.setattr(registry, "build_networks", _tiny_models)
    out = CliRunner().invoke(app, ["bench", "model", "--sizes", "lite", "--agents", "equivariant,transporter",
                                   "--batches", "1", "--repeats", "1", "--warmup", "0", "--threads", "1",
                                   "--json", str(tmp_path / "rows.json")])
    assert out.exit_code == 0, out.output
    last = out.output.strip().splitlines()[-1]
    rows = json.loads((tmp_path / "rows.json").read_text())
    eq = next(r for r in rows if r["agent"] == "equivariant")
    assert last.startswith("command=bench-model") and f"ratio=lite/b1:{eq['vs_transporter']:.2f}" in last


def test_precisions_are_timed_side_by_side_and_named_in_the_ratio(monkeypatch, tmp_path):
    from typer.testing import CliRunner

    from etn.cli import app

    monkeypatch.setattr(registry, "build_networks", _tiny_models)
    rows = bench.run(sizes=("lite",), agents=("transporter", "equivariant-place"), device="cpu", repeats=1,
                     warmup=0, batches=(1,), shape=(32, 32), precisions=("fp32", "bf16"))
    assert [(r["agent"], r["precision"]) for r in rows] == [
        ("transporter", "fp32"), ("transporter", "bf16"), ("equivariant-place", "fp32"), ("equivariant-place", "bf16")
    ]
    by = {(r["agent"], r["precision"]): r for r in rows}
    for p in ("fp32", "bf16"):  # each against the Transporter at the same precision
        assert by["equivariant-place", p]["vs_transporter"] == pytest.approx(
            by["equivariant-place", p]["step_s"] / by["transporter", p]["step_s"])
    # the same initial weights: the untrained losses agree to bfloat16 rounding
    assert by["transporter", "bf16"]["first_loss"] == pytest.approx(by["transporter", "fp32"]["first_loss"], rel=0.02)
    runner = CliRunner()
    out = runner.invoke(app, ["bench", "model", "--sizes", "lite", "--agents", "equivariant,transporter",
                              "--batches", "1", "--repeats", "1", "--warmup", "0", "--threads", "1",
                              "--precision", "fp32,bf16"])
    assert out.exit_code == 0, out.output
    last = out.output.strip().splitlines()[-1]
    assert "ratio=lite/b1:" in last and ",lite/b1/bf16:" in last, last
    bad = runner.invoke(app, ["bench", "model", "--sizes", "lite", "--precision", "fp16"])
    assert bad.exit_code != 0 and "precision must be one of fp32, bf16, got 'fp16'" in bad.output


def test_op_groups_partition_profiler_names():
    from etn.bench.profile import op_group

    assert op_group("aten::mkldnn_convolution") == "convolution forward"
    assert op_group("autograd::engine::evaluate_function: ConvolutionBackward0") == "convolution backward"
    assert op_group("aten::convolution_backward") == "convolution backward"
    assert op_group("aten::bmm") == "filter expansion"
    assert op_group("_ExpandChannelsLastBackward") == "filter expansion"
    assert op_group("aten::_to_copy") == "copies and casts"
    assert op_group("aten::upsample_bilinear2d_backward") == "upsampling"
    assert op_group("aten::max_pool2d_with_indices") == "pooling"
    assert op_group("aten::grid_sampler_2d") == "rotation lift (grid_sample)"
    assert op_group("aten::_fft_r2c") == "FFT correlation"
    assert op_group("aten::_log_softmax_backward_data") == "softmax and cross-entropy"
    assert op_group("aten::_fused_adam_") == "optimizer"
    assert op_group("etn:backward") == "python"
    assert op_group("aten::threshold_backward") == "element-wise (activations, adds, sums)"
    assert op_group("aten::empty_strided") == "allocation"
    assert op_group("aten::argmax") == "other"


def test_profile_writes_groups_networks_and_phases(monkeypatch, tmp_path):
    monkeypatch.setattr(registry, "build_networks", _tiny_models)
    bench.run(sizes=("lite",), agents=("transporter", "equivariant-place"), device="cpu", repeats=1, warmup=0,
              batches=(2,), shape=(32, 32), profile_dir=tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "equivariant-place-lite-fp32.md", "profiles.json", "shares.png", "transporter-lite-fp32.md"
    ]
    saved = json.loads((tmp_path / "profiles.json").read_text())
    assert sorted(saved) == ["equivariant-place lite fp32 act", "equivariant-place lite fp32 step",
                             "transporter lite fp32 act", "transporter lite fp32 step"]
    assert saved["transporter lite fp32 step"]["groups"]["convolution backward"] > 0
    assert (tmp_path / "shares.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    eq = (tmp_path / "equivariant-place-lite-fp32.md").read_text()
    tr = (tmp_path / "transporter-lite-fp32.md").read_text()
    assert "## training step, batch 2" in eq and "## act, batch 1" in eq
    for phase in ("| forward |", "| backward |", "| optimizer |", "| pick |"):
        assert phase in eq and phase in tr
    assert "| place.phi |" in eq and "| place.psi |" in eq  # the equivariant place's two U-Nets
    assert "| place.key |" in tr and "| place.query |" in tr
    assert "| convolution forward |" in eq and "| convolution backward |" in eq and "| FFT correlation |" in eq


def test_profile_call_accounts_for_the_call():
    from etn.bench.profile import profile_call

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.pick = torch.nn.Conv2d(4, 16, 3, padding=1)

    agent = Net()
    x = torch.randn(1, 4, 64, 64)
    result = profile_call(lambda: agent.pick(x).sum().backward(), "cpu", agent)
    groups = result["groups"]
    assert groups["convolution forward"] > 0 and groups["convolution backward"] > 0
    assert 0 < result["networks"]["pick"] <= result["wall_s"]
    # self times partition the profiled work: their sum is no more than the call took (a little slack)
    assert sum(groups.values()) <= 1.2 * result["wall_s"]


def test_profile_folder_that_cannot_be_made_fails_before_timing(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="cannot write profiles to"):
        bench.run(sizes=("lite",), agents=("transporter",), device="cpu", profile_dir=blocker / "profiles")
