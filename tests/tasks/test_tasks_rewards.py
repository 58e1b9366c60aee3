"""Rewards: bodies teleported onto (or next to) their targets, as a real test of the metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tasks_helpers import build, run_virtual_oracle, scene_world, teleport

from etn.sim import shapes
from etn.tasks import make_task, task_names
from etn.tasks.base import Goal, Task, compose, is_match, planar_pose


@pytest.fixture(scope="module")
def world():
    w = scene_world()
    yield w
    w.close()


def on_target(world, task, body, target, dx=0.0, dyaw=0.0, z=None, settle=True):
    teleport(world, body, target[0] + dx, target[1], target[2] + dyaw, z=z)
    if settle:
        world.settle()
    return task.reward(world)


def test_is_match_tolerances_and_symmetry():
    t = (0.5, 0.0, 0.3)
    assert is_match((0.509, 0.0, 0.3), t, 2 * math.pi)
    assert not is_match((0.511, 0.0, 0.3), t, 2 * math.pi)
    assert is_match((0.5, 0.0, 0.3 + math.radians(14)), t, 2 * math.pi)
    assert not is_match((0.5, 0.0, 0.3 + math.radians(16)), t, 2 * math.pi)
    assert is_match((0.5, 0.0, 0.3 + 2 * math.pi - 0.1), t, 2 * math.pi)  # wraps
    assert is_match((0.5, 0.0, 0.3 + math.pi / 2), t, math.pi / 2)
    assert not is_match((0.5, 0.0, 0.3 + math.pi / 2), t, math.pi)
    assert is_match((0.5, 0.0, 2.0), t, 0.0)  # rotation ignored


@pytest.mark.parametrize("seed", [1, 3, 5])
def test_block_insertion_teleport(world, seed):
    task = make_task("block-insertion")
    build(world, task, seed)
    (block,), target = task.goals[0].objects, task.goals[0].targets[0]
    # Into the slot: it physically fits (stays put) and earns full credit.
    reward, info = on_target(world, task, block, target, z=shapes.ELL_HEIGHT / 2 + 1e-3)
    assert reward == pytest.approx(1.0) and task.done()
    pose = planar_pose(world, block)
    assert np.hypot(*(pose[:2] - target[:2])) < 2e-3 and world.pose(block)[0][2] < 0.025

    build(world, task, seed)
    # 2 cm off, or turned by 30 degrees (the L has no symmetry): no credit (held above the slot).
    assert on_target(world, task, block, target, dx=0.02, z=0.2, settle=False)[0] == 0.0
    assert on_target(world, task, block, target, dyaw=math.radians(30), z=0.2, settle=False)[0] == 0.0
    assert on_target(world, task, block, target, dyaw=math.pi, z=0.2, settle=False)[0] == 0.0
    assert not task.done()
    assert on_target(world, task, block, target, dx=0.005, dyaw=math.radians(10), z=0.2,
                     settle=False)[0] == pytest.approx(1.0)


def test_align_box_corner_all_four_poses(world):
    task = make_task("align-box-corner")
    for k in range(4):
        build(world, task, 5)
        goal = task.goals[0]
        (box,) = goal.objects
        reward, _ = on_target(world, task, box, goal.targets[k])
        assert reward == pytest.approx(1.0), k
    build(world, task, 5)
    goal = task.goals[0]
    (box,) = goal.objects
    assert on_target(world, task, box, goal.targets[0], dx=0.02, settle=False)[0] == 0.0
    assert on_target(world, task, box, goal.targets[0], dyaw=math.radians(30), settle=False)[0] == 0.0


def test_align_box_corner_poses_share_the_corner(world):
    """All four target poses put one corner of the box on the marker's corner."""
    task = make_task("align-box-corner")
    build(world, task, 3)
    goal = task.goals[0]
    (box,) = goal.objects
    sx, sy, _ = world.p.getCollisionShapeData(box, -1)[0][3]  # the box's full extents
    corner = compose(goal.targets[0], (sx / 2, sy / 2, 0))[:2]
    for target in goal.targets:
        corners = [compose(target, (a * sx / 2, b * sy / 2, 0))[:2] for a in (-1, 1) for b in (-1, 1)]
        assert min(np.hypot(*(c - corner)) for c in corners) < 1e-6


def test_place_red_in_green_threshold_and_partial_credit(world):
    task = make_task("place-red-in-green")
    seed = next(s for s in range(1, 200, 2) if (build(world, task, s), task.goals[0].matches.shape[0])[1] >= 2)
    goal = task.goals[0]
    n = len(goal.objects)
    first, bowl = goal.objects[0], goal.targets[0]
    z = 0.3  # above everything: the metric ignores z
    assert on_target(world, task, first, bowl, dx=0.051, z=z, settle=False)[0] == 0.0
    reward, info = on_target(world, task, first, bowl, dx=0.049, dyaw=1.0, z=z, settle=False)
    assert reward == pytest.approx(1 / n) and info["score"] == pytest.approx(1 / n)
    # Knocking it away gives a negative delta.
    reward, _ = on_target(world, task, first, bowl, dx=0.2, z=z, settle=False)
    assert reward == pytest.approx(-1 / n) and task.total == pytest.approx(0.0)
    # Two blocks in the same bowl both count (Ravens allows shared targets).
    assert on_target(world, task, first, bowl, z=z, settle=False)[0] == pytest.approx(1 / n)
    reward, _ = on_target(world, task, goal.objects[1], bowl, dyaw=2.0, z=z + 0.1, settle=False)
    assert reward == pytest.approx(1 / n) and task.total == pytest.approx(2 / n)


def test_stack_block_pyramid_partial_credit_in_order(world):
    task = make_task("stack-block-pyramid")
    build(world, task, 1)
    rows = [(g.objects, g.targets) for g in task.goals]
    red, top = rows[2][0][0], rows[2][1][0]
    # The top block first earns nothing: only the bottom row is scored yet.
    assert on_target(world, task, red, top, z=0.3, settle=False)[0] == 0.0
    teleport(world, red, 0.3, 0.4, 0.0, z=0.02)
    world.settle()
    totals = []
    for level, (blocks, targets) in enumerate(rows):
        for k, block in enumerate(blocks):
            # Bottom blocks in the slots in reverse order: any block may use any slot.
            target = targets[len(targets) - 1 - k]
            z = 0.025 + 0.041 * level
            reward, _ = on_target(world, task, block, target, dyaw=math.pi / 2 * k, z=z)
            assert reward == pytest.approx(1 / 6, abs=1e-9), (level, k)
            totals.append(task.total)
    assert totals == pytest.approx([k / 6 for k in range(1, 7)]) and task.done()


def test_stack_block_pyramid_rotation_modulo_quarter_turn(world):
    task = make_task("stack-block-pyramid")
    build(world, task, 3)
    block, target = task.goals[0].objects[0], task.goals[0].targets[0]
    assert on_target(world, task, block, target, dyaw=math.radians(30), z=0.3, settle=False)[0] == 0.0
    assert on_target(world, task, block, target, dyaw=math.radians(-80), z=0.3,
                     settle=False)[0] == pytest.approx(1 / 6)  # -80 = +10 modulo 90


def test_zone_metric(world):
    world.reset()
    task = Task()
    task.reset(world, np.random.default_rng(0))
    body = shapes.box(world, (0.5, 0.0), (0.04, 0.04, 0.02))
    task.sizes[body] = (0.04, 0.04, 0.02)
    task.goals.append(Goal([body], [0.0], [[1]], np.zeros((0, 3)), metric="zone",
                           zone_pose=np.array([0.5, 0.0, 0.0]), zone_size=(0.1, 0.1)))
    assert task.goal_score(world, task.goals[0]) == pytest.approx(1.0)
    teleport(world, body, 0.55, 0.0, 0.0)  # half of it outside the zone
    assert task.goal_score(world, task.goals[0]) == pytest.approx(0.5)


# Not palletizing-boxes (its boxes spawn between actions), manipulating-rope and
# goal-cable-align (a bead cannot be teleported alone), sweeping-piles (it pushes) nor the
# gripper variants (their oracles plan grasps with the robot, which this scene-only world
# lacks): tests/tasks/test_tasks_more.py, test_sweeping_piles.py, test_gripper_tasks.py and
# test_goal_tasks.py run them.
@pytest.mark.parametrize("name", [n for n in task_names() if not n.endswith("-gripper") and n not in
                                  ("palletizing-boxes", "manipulating-rope", "goal-cable-align", "sweeping-piles")])
def test_oracle_with_ideal_motion_solves_every_scene(world, name):
    """The oracle's place pose lands the object on target (a perfect primitive)."""
    task = make_task(name)
    totals = [run_virtual_oracle(world, task, seed) for seed in range(1, 21, 2)]
    assert totals == pytest.approx([1.0] * len(totals))


def test_oracle_is_reproducible_and_none_when_solved(world):
    task = make_task("stack-block-pyramid")
    build(world, task, 5)
    a = task.oracle(world, np.random.default_rng(3))
    b = task.oracle(world, np.random.default_rng(3))
    assert all(np.array_equal(a[k], b[k]) for k in ("pick", "place"))
    assert a["pick"][2] == 0.0 and a["pick"].dtype == np.float32
    run_virtual_oracle(world, task, 5)
    assert task.done() and task.oracle(world, np.random.default_rng(0)) is None
