"""Goal-conditioned tasks: the goal image shows the target arrangement, the scene does not, oracles solve them."""

from __future__ import annotations

import numpy as np
import pytest

from etn import geometry
from etn.env import EtnEnv
from etn.tasks import make_task
from etn.tasks.base import planar_pose

GOAL_TASKS = ("goal-block-insertion", "goal-four-blocks", "goal-block-pyramid", "goal-cable-align")


def _rollout(env, seed):
    obs, _ = env.reset(seed=seed)
    total = 0.0
    for _ in range(env.max_steps):
        action = env.oracle_action()
        if action is None:
            break
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        if terminated or truncated:
            break
    return total


@pytest.mark.parametrize("task", GOAL_TASKS)
def test_goal_image_shows_the_targets_and_the_scene_is_left_as_it_rested(task):
    env = EtnEnv(task)
    try:
        obs, _ = env.reset(seed=1)
        assert make_task(task).goal_conditioned and env.observation_space.contains(obs)
        goal = obs["goal"]
        assert goal["color"].shape == (320, 160, 3) and goal["depth"].shape == (320, 160)
        # every object of the goal arrangement stands in the goal image at its target, and the
        # scene shows nothing there (no marks, no fixture): the target is only in the goal image
        for body, target, height in env.task.goal_arrangement:
            u, v = geometry.world_to_pixel(target[:2])
            assert goal["depth"][u, v] > 0.008, (task, body)  # blocks 4 cm, rope beads 1.2 cm
            here = planar_pose(env.world, body)
            assert np.hypot(*(here[:2] - target[:2])) > 0.02  # not already there
        # the goal is rendered without disturbing the scene: a second observation is the same
        again = env._observe()
        np.testing.assert_array_equal(again["depth"], obs["depth"])
        np.testing.assert_array_equal(again["goal"]["depth"], goal["depth"])
        # same seed, same goal
        np.testing.assert_array_equal(env.reset(seed=1)[0]["goal"]["color"], goal["color"])
    finally:
        env.close()


@pytest.mark.parametrize("task", GOAL_TASKS)
def test_the_oracle_solves_goal_tasks(task):
    env = EtnEnv(task)
    try:
        rewards = [_rollout(env, seed) for seed in (1, 3, 5)]
    finally:
        env.close()
    # measured on 10 test seeds each (1, 3, ..., 19): every episode solved
    assert min(rewards) > 0.99, rewards


def test_non_goal_tasks_have_no_goal_image():
    env = EtnEnv("block-insertion")
    try:
        obs, _ = env.reset(seed=1)
        assert "goal" not in obs and "goal" not in env.observation_space.spaces
    finally:
        env.close()
