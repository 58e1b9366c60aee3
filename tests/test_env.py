"""EtnEnv: gymnasium API, seeding, action validation, failures, and the oracles with the robot."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

try:
    import etn  # noqa: F401
except ImportError:  # run from the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from etn import env as etn_env
from etn.env import EtnEnv, gym_id, make_env, parse_action, register_envs
from etn.tasks import task_names

#: Test seeds (odd, as Ravens' test split) for the oracle episodes.
ORACLE_SEEDS = (1, 3, 5, 7, 9)
GOOD = {"pick": (0.5, 0.0, 0.0), "place": (0.5, 0.1, 1.0)}


@pytest.fixture(scope="module")
def env():
    e = EtnEnv("block-insertion")
    yield e
    e.close()


def test_spaces_and_first_observation(env):
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert obs["color"].shape == (320, 160, 3) and obs["color"].dtype == np.uint8
    assert obs["depth"].shape == (320, 160) and obs["depth"].dtype == np.float32
    assert obs["pixel_size"].shape == () and obs["pixel_size"] == np.float32(0.003125)
    assert obs["bounds"].shape == (3, 2) and obs["bounds"].dtype == np.float32
    state = info.pop("state")  # the ground-truth state (tests/tasks/test_gt_state.py)
    assert info == {"task": "block-insertion", "seed": 1, "total_reward": 0.0, "step": 0}
    assert state.shape == (2, 8) and state.dtype == np.float32
    assert obs["depth"].max() > 0.03  # the block and the fixture are in view
    low, high = env.action_space["pick"].low, env.action_space["pick"].high
    assert np.allclose(low, [0.25, -0.5, -math.pi]) and np.allclose(high, [0.75, 0.5, math.pi])
    assert env.action_space["place"] == env.action_space["pick"]


def test_same_seed_same_observation_and_oracle(env):
    obs1, _ = env.reset(seed=3)
    a1 = env.oracle_action()
    obs2, _ = env.reset(seed=3)
    a2 = env.oracle_action()
    assert all(np.array_equal(obs1[k], obs2[k]) for k in obs1)
    assert all(np.array_equal(a1[k], a2[k]) for k in ("pick", "place"))
    assert env.action_space.contains(a1)
    obs3, _ = env.reset(seed=5)
    assert not np.array_equal(obs1["depth"], obs3["depth"])
    # A reset without a seed reports the seed it drew, which rebuilds the scene.
    obs4, info = env.reset()
    obs5, _ = env.reset(seed=info["seed"])
    assert np.array_equal(obs4["depth"], obs5["depth"])


def test_oracle_episode_is_reproducible(env):
    def episode():
        obs, _ = env.reset(seed=11)
        actions, rewards = [], []
        for _ in range(env.max_steps):
            action = env.oracle_action()
            obs, reward, terminated, truncated, _ = env.step(action)
            actions.append(action)
            rewards.append(reward)
            if terminated or truncated:
                break
        return actions, rewards, obs

    (a1, r1, o1), (a2, r2, o2) = episode(), episode()
    assert r1 == r2 and sum(r1) == pytest.approx(1.0)
    assert all(np.array_equal(x[k], y[k]) for x, y in zip(a1, a2) for k in ("pick", "place"))
    assert all(np.array_equal(o1[k], o2[k]) for k in o1)


@pytest.mark.parametrize("action, words", [
    ({"pick": (0.5, 0.0, 0.0)}, ["missing ['place']"]),
    ({**GOOD, "push": (0, 0, 0)}, ["unexpected ['push']"]),
    ((0.5, 0.0, 0.0), ["dict"]),
    ({**GOOD, "pick": (0.5, 0.0)}, ["'pick'", "shape (3,)", "(2,)"]),
    ({**GOOD, "place": np.zeros((2, 3))}, ["'place'", "shape (3,)"]),
    ({**GOOD, "pick": (0.5, float("nan"), 0.0)}, ["'pick'", "finite", "nan"]),
    ({**GOOD, "place": (0.5, 0.0, float("inf"))}, ["'place'", "finite", "inf"]),
    ({**GOOD, "pick": (0.8, 0.0, 0.0)}, ["'pick'", "outside the workspace", "0.8000"]),
    ({**GOOD, "place": (0.5, -0.51, 0.0)}, ["'place'", "outside the workspace", "-0.5100"]),
    ({**GOOD, "pick": ("a", 0.0, 0.0)}, ["'pick'", "3 numbers"]),
])
def test_invalid_actions_raise_clear_value_errors(env, action, words):
    env.reset(seed=1)
    with pytest.raises(ValueError) as err:
        env.step(action)
    for word in words:
        assert word in str(err.value)
    assert env._steps == 0  # nothing ran


def test_theta_is_wrapped():
    pick, place = parse_action({"pick": (0.25, -0.5, math.pi), "place": (0.75, 0.5, 7.0)})
    assert pick == (0.25, -0.5, -math.pi)
    assert place[2] == pytest.approx(7.0 - 2 * math.pi) and -math.pi <= place[2] < math.pi


def test_failed_motion_ends_the_episode(env, monkeypatch):
    env.reset(seed=1)
    monkeypatch.setattr(env.task, "primitive", lambda world, pick, place: (False, "timeout"))
    obs, reward, terminated, truncated, info = env.step(GOOD)
    assert (reward, terminated, truncated, info["failure"]) == (0.0, True, False, "timeout")
    assert env.observation_space.contains(obs) and info["step"] == 1 and "motion" not in info

    def boom(world, pick, place):
        raise RuntimeError("IK exploded")

    env.reset(seed=1)
    monkeypatch.setattr(env.task, "primitive", boom)
    _, reward, terminated, _, info = env.step(GOOD)
    assert reward == 0.0 and terminated and "IK exploded" in info["failure"]


def test_truncation_at_max_steps(env, monkeypatch):
    env.reset(seed=1)
    monkeypatch.setattr(env.task, "primitive", lambda world, pick, place: (True, "done"))
    results = [env.step(GOOD) for _ in range(env.max_steps)]
    flags = [r[2:4] for r in results]
    assert flags == [(False, False)] * (env.max_steps - 1) + [(False, True)]
    info = results[-1][4]
    assert info["motion"] == "done" and info["step"] == env.max_steps and info["goals_left"] == 1


def test_render_modes():
    e = EtnEnv("align-box-corner", render_mode="rgb_array")
    try:
        obs, _ = e.reset(seed=1)
        frame = e.render()
        assert frame.shape == (320, 160, 3) and frame.dtype == np.uint8
        assert np.array_equal(frame, obs["color"])
    finally:
        e.close()
    with pytest.raises(ValueError, match="render_mode"):
        EtnEnv("align-box-corner", render_mode="human")


def test_unknown_task_lists_valid_names():
    with pytest.raises(ValueError) as err:
        make_env("stack-blocks")
    for name in task_names():
        assert name in str(err.value)


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")  # bounds are in metres
def test_registered_ids_and_check_env():
    register_envs()
    register_envs()  # idempotent
    assert gym_id("block-insertion") == "etn/BlockInsertion-v0"
    assert gym_id("stack-block-pyramid") == "etn/StackBlockPyramid-v0"
    for name in task_names():
        assert gym_id(name) in gymnasium.registry
    e = gymnasium.make("etn/BlockInsertion-v0")
    try:
        assert isinstance(e.unwrapped, EtnEnv) and e.unwrapped.task_name == "block-insertion"
        check_env(e.unwrapped)
    finally:
        e.close()


#: Long oracle episodes tested elsewhere (tests/tasks/test_gripper_tasks.py, test_goal_tasks.py).
TESTED_ELSEWHERE = ("palletizing-boxes-gripper", "goal-block-insertion", "goal-four-blocks", "goal-block-pyramid",
                    "goal-cable-align")


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in task_names() if n not in TESTED_ELSEWHERE])
def test_oracle_solves_test_seeds(name):
    e = make_env(name)
    try:
        totals, t0 = [], time.perf_counter()
        for seed in ORACLE_SEEDS:
            e.reset(seed=seed)
            total, steps = 0.0, 0
            while True:
                action = e.oracle_action()
                assert action is not None, (name, seed, steps)
                _, reward, terminated, truncated, info = e.step(action)
                assert "failure" not in info, (name, seed, info)
                total += reward
                steps += 1
                if terminated or truncated:
                    break
            assert info["total_reward"] == pytest.approx(total) and info["goals_left"] == 0
            totals.append(total)
        assert totals == pytest.approx([1.0] * len(ORACLE_SEEDS)), (name, totals)
        print(f"{name}: {(time.perf_counter() - t0) / len(ORACLE_SEEDS):.2f} s/episode")
    finally:
        e.close()


def test_metadata_and_renderer(env):
    assert etn_env.EtnEnv.metadata == {"render_modes": ["rgb_array"], "render_fps": 4}
    assert isinstance(env.renderer, str) and env.renderer


def test_split_sets_the_task_mode_and_is_validated():
    env = EtnEnv("assembling-kits", split="test")
    try:
        assert env.task.mode == "test"
    finally:
        env.close()
    with pytest.raises(ValueError, match="split must be"):
        EtnEnv("assembling-kits", split="validation")
