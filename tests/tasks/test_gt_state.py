"""The ground-truth state (etn.state): each task's fixed slot order, padding and mask."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tasks_helpers import build, scene_world

from etn import state as gt
from etn.env import EtnEnv
from etn.sim import shapes
from etn.sim.objects import extent
from etn.tasks import make_task, task_names
from etn.tasks.base import planar_pose


@pytest.fixture(scope="module")
def world():
    w = scene_world()
    yield w
    w.close()


def _row_of(world, body) -> np.ndarray:
    x, y, yaw = planar_pose(world, body)
    return gt.state_row(x, y, yaw, world.extent(body))


def _check_rows(state, world, bodies, start):
    for k, body in enumerate(bodies):
        np.testing.assert_allclose(state[start + k], _row_of(world, body), atol=1e-6)


def test_block_insertion_state_is_the_block_then_its_fixture():
    env = EtnEnv("block-insertion")
    try:
        _, info = env.reset(seed=0)
        state = info["state"]
        assert state.shape == (2, gt.N_FEATURES) and state.dtype == np.float32
        task, world = env.task, env.world
        block, fixture = task.goals[0].objects[0], world.fixed_ids[0]
        _check_rows(state, world, [block, fixture], 0)
        np.testing.assert_allclose(state[0, gt.SX:gt.SZ + 1], extent(shapes.ell_parts()), atol=1e-6)
        np.testing.assert_allclose(state[1, gt.SX:gt.SZ + 1], extent(shapes.ell_fixture_parts()), atol=1e-6)
        assert state[:, gt.PRESENT].tolist() == [1, 1]
        # after a step the rows follow the bodies (the oracle's action puts the block in its slot)
        target = task.goals[0].targets[0]
        _, _, _, _, info = env.step(env.oracle_action())
        _check_rows(info["state"], world, [block, fixture], 0)
        assert np.hypot(*(info["state"][0, :2] - target[:2])) < 0.01
    finally:
        env.close()


def test_place_red_in_green_state_pads_each_role_to_its_maximum(world):
    task = make_task("place-red-in-green")
    assert task.state_slots == (("objects", 3), ("fixtures", 3), ("others", 10)) and task.state_size() == 16
    seen_padding = False
    for seed in (0, 2, 4, 6):
        build(world, task, seed)
        state = task.state(world)
        assert state.shape == (16, gt.N_FEATURES)
        goal = task.goals[0]
        blocks, bowls = goal.objects, sorted(world.fixed_ids)
        # red blocks first (goal order), then the green bowls (their targets), then the distractors
        _check_rows(state, world, blocks, 0)
        _check_rows(state, world, bowls, 3)
        np.testing.assert_allclose(state[3:3 + len(bowls), :2], goal.targets[:, :2], atol=1e-3)
        distractors = sorted(set(world.rigid_ids) - set(blocks))
        _check_rows(state, world, distractors, 6)
        present = state[:, gt.PRESENT]
        assert present[:3].tolist() == [1] * len(blocks) + [0] * (3 - len(blocks))
        assert present[3:6].tolist() == [1] * len(bowls) + [0] * (3 - len(bowls))
        assert present[6:].tolist() == [1] * len(distractors) + [0] * (10 - len(distractors))
        assert not state[present == 0].any()  # padding rows are all zero
        seen_padding |= len(blocks) < 3
    assert seen_padding


def test_align_box_corner_state_is_the_box_then_the_corner_marker():
    env = EtnEnv("align-box-corner")
    try:
        _, info = env.reset(seed=2)
        state = info["state"]
        assert state.shape == (2, gt.N_FEATURES)
        box, marker = env.task.goals[0].objects[0], env.world.fixed_ids[0]
        _check_rows(state, env.world, [box, marker], 0)
        size = state[0, gt.SX:gt.SZ + 1]
        assert np.all(size >= np.array(env.task.SIZE_LOW) - 1e-6) and np.all(size <= env.task.SIZE_HIGH)
        assert math.isclose(np.hypot(state[0, gt.COS], state[0, gt.SIN]), 1.0, abs_tol=1e-6)
    finally:
        env.close()


def test_bodies_off_the_table_are_absent(world):
    task = make_task("palletizing-boxes")
    build(world, task, 0)
    state = task.state(world)
    assert state.shape == (19, gt.N_FEATURES)
    present = state[:, gt.PRESENT]
    assert present[:18].sum() == 1 and present[18] == 1  # one box spawned (the others wait); the pallet
    assert not state[present == 0].any()


@pytest.mark.parametrize("name", [n for n in task_names() if not n.endswith("-gripper")])
def test_every_task_layout_holds_its_scene(world, name):
    task = make_task(name)
    assert task.state_slots, f"{name} declares no state layout"
    for seed in (0, 2):
        world.reset()
        task.reset(world, np.random.default_rng(seed))
        state = gt.check_state(task.state(world), task.state_size())
        assert state[:, gt.PRESENT].sum() >= 1


def test_check_state_names_the_problem():
    good = np.stack([gt.state_row(0.5, 0.0, 0.3, (0.04, 0.04, 0.04)), gt.empty_state(1)[0]])
    gt.check_state(good, 2)
    with pytest.raises(ValueError, match="has 2 slots, this policy's task layout has 3"):
        gt.check_state(good, 3)
    with pytest.raises(ValueError, match=r"shape \(S, 8\)"):
        gt.check_state(good[:, :7])
    bad = good.copy()
    bad[1, 0] = 0.4
    with pytest.raises(ValueError, match="present = 0 must be all zero"):
        gt.check_state(bad)
    bad = good.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        gt.check_state(bad)
