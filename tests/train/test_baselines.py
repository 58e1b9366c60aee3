"""The other Table 1 baselines (Form2Fit, Conv-MLP, GT-State MLP and its 2-step variant) through
the pipeline: they learn on one demonstration, save and load, and act through `etn evaluate`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from etn import state as gt
from etn.agents.registry import AGENTS, inputs_of
from etn.cli import app
from etn.config import TrainConfig
from etn.data.episodes import EpisodeDir, episode_filename, load_episode, save_episode
from etn.train import train

BASELINES = ("form2fit", "conv-mlp", "gt-state-mlp", "gt-state-mlp-2step")
#: SGD steps of the learning check (Form2Fit's step is the slowest, ~2 s on 2 busy cores)
STEPS = {"form2fit": 6, "conv-mlp": 20, "gt-state-mlp": 20, "gt-state-mlp-2step": 20}


@pytest.fixture(scope="module")
def runs(bi_demos, tmp_path_factory, one_thread):
    """One short run per baseline on the one block-insertion demo, without augmentation
    (the same sample every step, so its loss must fall)."""
    root = tmp_path_factory.mktemp("baselines")
    out = {}
    for name in BASELINES:
        out[name] = root / name
        train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out[name]), agent=name,
                          steps=STEPS[name], augment=False, device="cpu"), progress=False)
    return out


def test_the_baselines_are_listed():
    result = CliRunner().invoke(app, ["agents"])
    assert result.exit_code == 0, result.output
    for name in BASELINES:
        assert name in result.output and AGENTS[name].kind != "pick-place"
    assert [inputs_of(n) for n in BASELINES] == ["image", "image", "state", "state"]


@pytest.mark.parametrize("name", BASELINES)
def test_a_few_steps_on_one_demo_lower_the_loss(runs, name):
    records = [json.loads(line) for line in (runs[name] / "metrics.jsonl").read_text().splitlines()]
    losses = [r["loss"] for r in records if "loss" in r]
    assert len(losses) >= 2 and losses[-1] < losses[0] - 0.5, losses
    config = json.loads((runs[name] / "config.json").read_text())
    assert config["agent"] == name and config["state_slots"] == (2 if inputs_of(name) == "state" else 0)


@pytest.mark.parametrize("name", BASELINES)
def test_the_trained_policy_acts_through_etn_evaluate(runs, name):
    result = CliRunner().invoke(app, ["evaluate", str(runs[name]), "--episodes", "1", "--device", "cpu"])
    assert result.exit_code == 0, result.output
    summary = result.output.strip().splitlines()[-1]
    assert f"agent={name}" in summary and "episodes=1" in summary, summary


def test_gt_state_policies_take_the_state_instead_of_images(runs, bi_demos):
    import etn

    ep = EpisodeDir(bi_demos)[0]
    for name in ("gt-state-mlp", "gt-state-mlp-2step"):
        policy = etn.load_policy(runs[name], device="cpu")
        action = policy.act({"state": ep.state[0]})  # no images needed
        assert set(action) == {"pick", "place"}
        for key in ("pick", "place"):
            x, y, theta = action[key]
            assert 0.25 <= x <= 0.75 and -0.5 <= y <= 0.5 and -np.pi <= theta < np.pi
        with pytest.raises(ValueError, match=r"sees the ground-truth state, not images: the observation needs "
                                             r"obs\['state'\]"):
            policy.act({k: v for k, v in ep.obs(0).items() if k != "state"})
        with pytest.raises(ValueError, match="has 3 slots, this policy's task layout has 2"):
            policy.act({"state": np.concatenate([ep.state[0], gt.empty_state(1)])})


def test_the_gt_state_mlp_fits_its_demonstration(bi_demos, tmp_path):
    """Long enough on one sample, the mixture's mode reproduces the demonstrated action."""
    import etn

    out = tmp_path / "fit"
    train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), agent="gt-state-mlp", steps=400,
                      augment=False, device="cpu", lr=3e-4), progress=False)
    ep = EpisodeDir(bi_demos)[0]
    action = etn.load_policy(out, device="cpu").act(ep.obs(0))
    np.testing.assert_allclose(action["pick"][:2], ep.pick[0][:2], atol=0.02)
    np.testing.assert_allclose(action["place"][:2], ep.place[0][:2], atol=0.02)
    turn = (action["place"][2] - action["pick"][2]) - (ep.place[0][2] - ep.pick[0][2])
    assert abs((turn + np.pi) % (2 * np.pi) - np.pi) < 0.2


def test_gt_state_training_on_demos_without_states_is_one_clear_error(bi_demos, tmp_path):
    old = tmp_path / "old-demos"
    old.mkdir()
    ep = load_episode(next(bi_demos.glob("*.npz")))
    ep.state, ep.format_version = None, 2
    save_episode(old / episode_filename(0, ep.seed), ep)
    with pytest.raises(ValueError, match=r"1 of the 1 episodes store no ground-truth state, which agent "
                                         r"'gt-state-mlp' trains on; regenerate the demonstrations"):
        train(TrainConfig(task="block-insertion", data=str(old), out=str(tmp_path / "run"), agent="gt-state-mlp",
                          steps=1), progress=False)
    assert not (tmp_path / "run").exists()
    result = CliRunner().invoke(app, ["train", "block-insertion", "--data", str(old), "--out", str(tmp_path / "r2"),
                                      "--agent", "gt-state-mlp", "--steps", "1"])
    assert result.exit_code == 2
    assert "regenerate the demonstrations" in result.output and len(result.output.strip().splitlines()) == 1


def test_form2fit_refuses_the_gripper(tmp_path):
    from etn.agents.registry import build_agent

    with pytest.raises(ValueError, match="'form2fit' is a suction agent"):
        build_agent(TrainConfig(task="block-insertion-gripper", data="x", out=str(tmp_path), agent="form2fit",
                                gripper=True))
