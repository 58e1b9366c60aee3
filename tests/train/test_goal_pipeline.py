"""The goal image through demos -> episodes -> dataset -> training -> policy, and its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from etn.config import TrainConfig
from etn.data.dataset import DemoDataset
from etn.data.episodes import FORMAT_VERSION, EpisodeDir, load_episode, save_episode
from etn.train import train


@pytest.fixture(scope="module")
def goal_demos(tmp_path_factory):
    from etn.demos import generate

    out = tmp_path_factory.mktemp("goal") / "goal-block-insertion-train"
    generate("goal-block-insertion", "train", 1, out, progress=False)
    return out


def test_episodes_keep_the_goal_image_and_older_files_still_load(goal_demos, tmp_path):
    ep = EpisodeDir(goal_demos)[0]
    assert ep.has_goal and ep.goal_color.shape == (320, 160, 3) and ep.goal_depth.dtype == np.float32
    assert "goal" in ep.obs(0) and ep.format_version == FORMAT_VERSION
    # a version-1 file (no goal arrays) reads as before
    old = load_episode(next(goal_demos.glob("*.npz")))
    old.goal_color = old.goal_depth = None
    old.format_version = 1
    path = save_episode(tmp_path / "000000-seed0.npz", old)
    again = load_episode(path)
    assert not again.has_goal and again.format_version == 1 and "goal" not in again.obs(0)


def test_the_goal_image_turns_with_the_scene_under_augmentation(goal_demos):
    data = DemoDataset(goal_demos, 1, augment=True)
    assert data.has_goal
    # make the goal image equal to the scene: after any augmentation they must still be equal
    data.goal_color[0], data.goal_depth[0] = data.color[0], data.depth[0]
    rng = np.random.default_rng(0)
    for _ in range(3):
        s = data.sample(0, rng)
        assert s["goal_color"].shape == s["color"].shape
        np.testing.assert_array_equal(s["goal_color"].numpy(), s["color"].numpy())
        np.testing.assert_array_equal(s["goal_depth"].numpy(), s["depth"].numpy())


def test_a_goal_stack_agent_learns_and_its_policy_needs_the_goal(goal_demos, tmp_path):
    import etn

    out = tmp_path / "run"
    config = TrainConfig(task="goal-block-insertion", data=str(goal_demos), out=str(out),
                         agent="equivariant-goal-stack", steps=8, augment=False)
    train(config, progress=False)
    records = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    losses = [r["loss"] for r in records if "loss" in r]
    assert losses[-1] < 0.8 * losses[0], losses
    policy = etn.load_policy(out, device="cpu")
    obs = EpisodeDir(goal_demos)[0].obs(0)
    action = policy.act(obs)
    assert set(action) == {"pick", "place"}
    with pytest.raises(ValueError, match=r"goal-conditioned: the observation needs obs\['goal'\]"):
        policy.act({k: v for k, v in obs.items() if k != "goal"})
    with pytest.raises(ValueError, match="goal image: observation 'depth'"):
        policy.act({**obs, "goal": {"color": obs["color"], "depth": obs["depth"] * 1000}})
    # `etn show --policy` passes the episode's goal image and draws it first
    from typer.testing import CliRunner

    from etn.cli import app
    from etn.viz.heatmaps import render_policy

    png = tmp_path / "heat.png"
    shown = CliRunner().invoke(app, ["show", str(goal_demos), "--policy", str(out), "--out", str(png)])
    assert shown.exit_code == 0, shown.output
    assert png.stat().st_size > 10_000
    fig, _ = render_policy(policy, obs)
    assert [ax.get_title() for ax in fig.axes[:2]] == ["goal image", "colour, policy action"]


def test_goal_tasks_and_goal_agents_are_not_mixed_with_the_others(goal_demos, bi_demos, tmp_path):
    with pytest.raises(ValueError, match="goal-block-insertion is goal-conditioned: train a goal agent"):
        train(TrainConfig(task="goal-block-insertion", data=str(goal_demos), out=str(tmp_path / "a"), steps=1),
              progress=False)
    with pytest.raises(ValueError, match="'transporter-goal-stack' is goal-conditioned: it needs a goal-conditioned"):
        train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(tmp_path / "b"), steps=1,
                          agent="transporter-goal-stack"), progress=False)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
