"""Regression guard on the cost of an oracle episode, in simulation steps (not wall time)."""

import numpy as np
import pytest

from etn.demos import run_episode
from etn.env import EtnEnv

#: Test seeds, and the step budgets. The straight-line motions at a fixed 0.32 m travel
#: height this replaced took 1300-1450 steps per block-insertion episode; the current
#: motions take 650-1200 (about 950 on average).
SEEDS = (1, 3, 5, 7, 9)
MAX_STEPS = 1150
MAX_MEAN_STEPS = 1000


@pytest.fixture(scope="module")
def env():
    e = EtnEnv("block-insertion")
    yield e
    e.close()


def test_block_insertion_oracle_episode_sim_steps(env):
    steps = []
    for seed in SEEDS:
        result = run_episode(env, seed)
        assert result["total_reward"] > 0.99, seed
        steps.append(env.world.steps)  # physics steps since the reset, the reset's settle included
        # It rose RETREAT above the release (hidden from the camera, it need not go higher),
        # clear of everything in the scene.
        tops = [env.world.p.getAABB(b)[1][2] for b in env.world.rigid_ids + env.world.fixed_ids]
        assert env.world.robot.tip_pose()[0][2] > max(tops) + 0.02
        assert env.world.robot.body in env.world.camera_hidden_ids
    assert max(steps) < MAX_STEPS, steps
    assert np.mean(steps) < MAX_MEAN_STEPS, steps


def test_an_episode_does_not_depend_on_the_episodes_before_it(env):
    """The robot is kept across resets: an episode replays bit for bit in a fresh env."""
    run_episode(env, 11)
    first = run_episode(env, 3)
    fresh = EtnEnv("block-insertion")
    try:
        again = run_episode(fresh, 3)
        assert fresh.world.steps == env.world.steps
    finally:
        fresh.close()
    for key in ("color", "depth", "pick", "place", "rewards"):
        np.testing.assert_array_equal(first[key], again[key])
