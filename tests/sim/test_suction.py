"""Suction pick-and-place, failures and reach."""

import math

import numpy as np
import pytest

from etn.sim import World, box
from etn.sim import camera
from etn.sim.moves import RETREAT, TRAVEL_Z


@pytest.fixture(scope="module")
def world():
    w = World()
    yield w
    w.close()


def _yaw(world, body):
    return world.p.getEulerFromQuaternion(world.pose(body)[1])[2]


def _angle_diff(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def test_pick_place_moves_and_turns_a_block(world):
    world.reset()
    block = box(world, (0.02, 0.02, 0.02), (0.4, 0.2), yaw=0.2, color=(1, 0, 0, 1))
    assert world.settle()
    steps0 = world.steps
    ok, reason = world.pick_place((0.4, 0.2, 0.0), (0.6, -0.3, math.pi / 2))
    assert ok and reason == "placed", reason
    assert world.steps - steps0 < 2500
    assert world.settle()
    pos, _ = world.pose(block)
    assert np.linalg.norm(pos[:2] - [0.6, -0.3]) < 0.005
    assert abs(pos[2] - 0.02) < 1e-3  # resting on the table
    assert _angle_diff(_yaw(world, block), 0.2 + math.pi / 2) < math.radians(3)
    assert not world.effector.check_grasp()
    # It rose RETREAT from where it let go (the camera does not see the robot anyway).
    assert world.robot.tip_pose()[0][2] == pytest.approx(0.04 + RETREAT, abs=0.005)


def test_turns_of_any_size_and_stacking(world):
    world.reset()
    a = box(world, (0.02, 0.02, 0.02), (0.3, -0.4))
    b = box(world, (0.02, 0.02, 0.02), (0.7, 0.4))
    assert world.settle()
    ok, reason = world.pick_place((0.3, -0.4, 2.0), (0.7, 0.4, 2.0 - 3.0))  # turn by -3 rad
    assert ok and reason == "placed", reason
    assert world.settle()
    pos, _ = world.pose(a)
    assert np.linalg.norm(pos[:2] - [0.7, 0.4]) < 0.005 and abs(pos[2] - 0.06) < 2e-3
    assert _angle_diff(_yaw(world, a), -3.0) < math.radians(3)
    assert _angle_diff(_yaw(world, b), 0.0) < math.radians(1)


def test_fixed_body_cannot_be_picked(world):
    world.reset()
    fixture = box(world, (0.05, 0.05, 0.01), (0.5, 0.1), fixed=True)
    ok, reason = world.pick_place((0.5, 0.1, 0.0), (0.6, -0.2, 0.0))
    assert ok and reason == "nothing grasped"
    assert not world.effector.check_grasp()
    np.testing.assert_allclose(world.pose(fixture)[0], [0.5, 0.1, 0.01], atol=1e-9)
    assert world.robot.tip_pose()[0][2] > TRAVEL_Z - 0.005


def test_empty_pick(world):
    world.reset()
    ok, reason = world.pick_place((0.5, 0.0, 0.0), (0.6, 0.0, 0.0))
    assert ok and reason == "nothing grasped"


@pytest.mark.parametrize("place", [(1.5, 0.0, 0.0), (0.05, 0.0, 0.0), (0.5, 1.2, 0.0)])
def test_impossible_target_fails_cleanly(world, place):
    world.reset()
    block = box(world, (0.02, 0.02, 0.02), (0.5, 0.0))
    assert world.settle()
    steps0 = world.steps
    ok, reason = world.pick_place((0.5, 0.0, 0.0), place)
    assert not ok and "reach" in reason
    assert world.steps == steps0  # checked before moving
    np.testing.assert_allclose(world.pose(block)[0], [0.5, 0.0, 0.02], atol=1e-3)


def test_move_budget_exhaustion_returns_reason(world):
    world.reset()
    ok, reason = world.robot.move_tip((0.7, 0.4, 0.1), 0.0, max_steps=10)
    assert not ok and "budget" in reason


def test_reach_whole_workspace(world):
    """Top-down at heights 0..0.32 m (the travel height) over a grid including the corners,
    at wrist angles across the range pick_place uses."""
    world.reset()
    robot = world.robot
    misses = []
    for x in np.linspace(0.25, 0.75, 5):
        for y in np.linspace(-0.5, 0.5, 5):
            for z in (0.0, 0.15, 0.3, TRAVEL_Z):
                for j7 in (-2.7, 0.0, 2.7):
                    yaw = robot.wrist_angle((x, y), 0.0) - j7
                    if not robot.reachable((x, y, z), yaw):
                        misses.append((x, y, z, j7))
    assert misses == []


def test_robot_is_above_the_view_at_home_and_never_seen_by_the_camera(world):
    def lowest_over_workspace():
        p, low = world.p, np.inf
        for body in (world.robot.body, world.effector.cup):
            for link in range(-1, p.getNumJoints(body)):
                lo, hi = p.getAABB(body, link)
                if hi[0] > 0.25 and lo[0] < 0.75 and hi[1] > -0.5 and lo[1] < 0.5:
                    low = min(low, lo[2])
        return low

    world.reset()
    assert lowest_over_workspace() > 0.28
    box(world, (0.02, 0.02, 0.02), (0.5, 0.1))
    # After a pick-place the arm waits low, just above the block; the heightmap is the
    # one taken with the arm sent home (teleported: the block does not move).
    assert world.pick_place((0.5, 0.1, 0.0), (0.6, -0.2, 0.0))[0]
    world.settle()
    assert lowest_over_workspace() < 0.1
    low = camera.render(world)
    assert world.robot.go_home()
    world.effector.snap()
    assert lowest_over_workspace() > 0.28
    at_home = camera.render(world)
    np.testing.assert_array_equal(low["color"], at_home["color"])
    np.testing.assert_array_equal(low["depth"], at_home["depth"])