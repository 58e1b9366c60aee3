"""The deployment API: load a run, act in world coordinates, reject bad input clearly."""

import numpy as np
import pytest

from etn import geometry
from etn.config import TrainConfig
from etn.train import train


@pytest.fixture(scope="module")
def run_dir(bi_demos, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "policy"
    train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=1), progress=False)
    return out


def _obs():
    return {
        "color": np.zeros((320, 160, 3), np.uint8),
        "depth": np.zeros((320, 160), np.float32),
        "pixel_size": geometry.PIXEL_SIZE,
        "bounds": geometry.BOUNDS.copy(),
    }


def test_act_returns_world_poses_inside_the_workspace(run_dir):
    import etn

    policy = etn.load_policy(run_dir, device="cpu")
    action = policy.act(_obs())
    assert set(action) == {"pick", "place"}
    for key in ("pick", "place"):
        x, y, theta = action[key]
        assert geometry.in_workspace((x, y)) and -np.pi <= theta < np.pi


def test_a_policy_acts_at_the_runs_precision_or_the_one_asked_for(run_dir):
    import etn

    fp32 = etn.load_policy(run_dir, device="cpu")
    assert fp32.agent.precision == "fp32"  # the run trained (and saved) at fp32
    bf16 = etn.load_policy(run_dir, device="cpu", precision="bf16")
    assert bf16.agent.precision == "bf16"
    a, b = fp32.plan(_obs()), bf16.plan(_obs())
    assert b["pick_logits"].dtype == a["pick_logits"].dtype == b["place_logits"].dtype
    # the same pick map to bfloat16 rounding (the heads run in float32); the place maps depend on
    # the pick's argmax, which on this nearly flat one-step map may differ between the two
    scale = float(a["pick_logits"].abs().max())
    assert float((a["pick_logits"] - b["pick_logits"]).abs().max()) < 0.05 * scale
    with pytest.raises(ValueError, match="precision must be one of fp32, bf16"):
        etn.load_policy(run_dir, device="cpu", precision="int8")


def test_policy_import_does_not_load_the_simulator(run_dir):
    import subprocess
    import sys

    code = (
        "import sys, etn; p = etn.load_policy(sys.argv[1], device='cpu'); "
        "assert 'pybullet' not in sys.modules, 'pybullet was imported'"
    )
    subprocess.run([sys.executable, "-c", code, str(run_dir)], check=True)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda o: o.update(color=np.zeros((160, 320, 3), np.uint8)), "'color' must have shape"),
        (lambda o: o.update(color=np.zeros((320, 160, 3), np.float32)), "'color' must be uint8"),
        (lambda o: o.update(depth=np.zeros((320, 160, 1), np.float32)), "'depth' must have shape"),
        (lambda o: o["depth"].__setitem__((3, 4), np.nan), "NaN"),
        (lambda o: o.update(pixel_size=0.005), "pixel_size"),
        (lambda o: o.pop("depth"), "missing 'depth'"),
    ],
)
def test_bad_observations_raise_clear_value_errors(run_dir, change, message):
    import etn

    policy = etn.load_policy(run_dir, device="cpu")
    obs = _obs()
    change(obs)
    with pytest.raises(ValueError, match=message):
        policy.act(obs)


def test_missing_run_is_a_clear_error(tmp_path):
    import etn

    with pytest.raises(ValueError, match="no run folder or checkpoint"):
        etn.load_policy(tmp_path / "nope")


def test_log_probs_are_a_normalised_distribution_over_pixels():
    import torch

    from etn.viz.heatmaps import _log_probs

    logits = torch.randn(2, 5, 7)
    maps = _log_probs(logits)
    assert maps.shape == (5, 7)
    joint = torch.softmax(logits.reshape(-1), 0).reshape(2, 5, 7)
    np.testing.assert_allclose(10.0 ** maps, joint.max(0).values.numpy(), rtol=1e-5)


def test_show_policy_draws_heatmaps_and_reports_the_demo_pick_probability(run_dir, bi_demos, tmp_path):
    from typer.testing import CliRunner

    from etn.cli import app

    out = tmp_path / "heat.png"
    result = CliRunner().invoke(app, ["show", str(bi_demos), "--policy", str(run_dir), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 10_000
    fields = dict(kv.split("=", 1) for kv in result.output.strip().splitlines()[-1].split())
    assert 0.0 < float(fields["p_demo_pick"]) <= 1.0
    bad = CliRunner().invoke(app, ["show", str(bi_demos), "--policy", str(run_dir), "--step", "9",
                                   "--out", str(tmp_path / "x.png")])
    assert bad.exit_code != 0 and "out of range" in bad.output
