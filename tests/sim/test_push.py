"""The spatula and the push primitive: mounting, pushing cubes, bad and unreachable pushes."""

import math

import numpy as np
import pybullet
import pytest

from etn.sim import World
from etn.sim import push as push_module
from etn.sim.push import END_BACK, START_BACK, TRAVEL_Z, push, push_line
from etn.sim.spatula import Spatula
from etn.tasks.sweeping_piles import CUBE_SIZE, make_cube


@pytest.fixture(scope="module")
def world():
    w = World(effector="spatula")
    yield w
    w.close()


def cube(world, x, y, yaw=0.0):
    p = world.p
    half = [CUBE_SIZE / 2] * 3
    return make_cube(world, x, y, yaw, p.createCollisionShape(p.GEOM_BOX, halfExtents=half),
                     p.createVisualShape(p.GEOM_BOX, halfExtents=half))


def xy(world, body):
    return world.pose(body)[0][:2]


def test_spatula_is_mounted_under_the_hand(world):
    world.reset()
    tool = world.effector
    assert isinstance(tool, Spatula) and world.robot.tool_length == pytest.approx(Spatula.tool_length)
    assert tool.bodies() == [tool.blade] and tool.constraints() == [tool.mount]
    assert tool.blade in world.camera_hidden_ids and world.kind(tool.blade) is None
    assert world.p.getPhysicsEngineParameters()["numSolverIterations"] == Spatula.SOLVER_ITERATIONS
    # The blade's bottom edge is the tool tip, and it faces the hand's x axis.
    tip, yaw, _ = world.robot.tip_pose()
    lo, hi = world.p.getAABB(tool.blade)
    assert lo[2] == pytest.approx(tip[2], abs=2e-3)
    assert not tool.activate() and not tool.check_grasp() and not tool.detect_contact()
    tool.release()  # a no-op
    world.reset()  # soft reset: the same blade, still mounted
    assert tool.bodies() == [tool.blade] and world.effector is tool


def test_push_line_follows_ravens_adjustments():
    pos0, pos1, u = push_line((0.4, 0.1), (0.6, 0.1))
    assert np.allclose(u, [1, 0]) and np.allclose(pos0, [0.4 - START_BACK, 0.1])
    assert np.allclose(pos1, [0.6 - END_BACK, 0.1])
    # At the workspace edge the start is not moved out of it.
    pos0, _, _ = push_line((0.26, 0.0), (0.5, 0.0))
    assert pos0[0] == pytest.approx(0.25)
    assert push_line((0.5, 0.0), (0.52, 0.0))[2] is None  # the blade would not move forward


def test_push_moves_cubes_along_the_push(world):
    world.reset()
    a, b = cube(world, 0.42, 0.15), cube(world, 0.45, 0.16, yaw=0.5)
    other = cube(world, 0.45, -0.2)  # away from the push
    ok, reason = push(world, (0.42, 0.15, 1.0), (0.62, 0.15, -2.0))  # thetas are ignored
    assert ok and reason == "pushed", reason
    world.settle()
    for body in (a, b):
        x, y = xy(world, body)
        assert 0.56 < x < 0.6 and abs(y - 0.15) < 0.025, (x, y)  # just ahead of the blade's stop
    assert np.allclose(xy(world, other), (0.45, -0.2), atol=1e-4)
    tip, _, _ = world.robot.tip_pose()
    assert tip[2] == pytest.approx(TRAVEL_Z, abs=3e-3)
    # A diagonal push the other way: the cube moves along the push direction.
    start = xy(world, a)
    direction = np.array([-1.0, -1.0]) / math.sqrt(2)
    ok, reason = push(world, (*start, 0.0), (*(start + 0.2 * direction), 0.0))
    assert ok, reason
    world.settle()
    moved = xy(world, a) - start
    along = moved @ direction
    assert 0.12 < along < 0.18 and abs(moved @ np.array([-direction[1], direction[0]])) < 0.02, moved


def test_a_sleeping_cube_wakes_when_pushed(world):
    world.reset()
    body = cube(world, 0.5, -0.1)  # make_cube puts it to sleep
    world.step(10)
    assert np.allclose(pybullet.getBaseVelocity(body, physicsClientId=world.p._client)[0], 0.0)
    ok, reason = push(world, (0.5, -0.1, 0.0), (0.5, 0.1, 0.0))
    assert ok, reason
    world.settle()
    x, y = xy(world, body)
    assert abs(x - 0.5) < 0.01 and 0.04 < y < 0.07


def test_short_bad_and_unreachable_pushes_do_not_raise(world):
    world.reset()
    body = cube(world, 0.5, 0.0)
    steps = world.steps
    assert push(world, (0.5, 0.0, 0.0), (0.52, 0.0, 0.0)) == (True, "too short to push")
    assert push(world, (0.5, 0.0, 0.0), (0.5, 0.0, 0.0)) == (True, "too short to push")
    assert world.steps == steps
    for pick, place in [((2.0, 0.0, 0.0), (2.3, 0.0, 0.0)), ((0.5, 0.0, 0.0), (0.5, 3.0, 0.0)),
                        ((-1.0, 0.0, 0.0), (0.5, 0.0, 0.0))]:
        ok, reason = push(world, pick, place)
        assert not ok and "out of reach" in reason, reason
    ok, reason = push(world, None, (0.5, 0.0, 0.0))
    assert not ok and "push needs" in reason
    ok, reason = push(world, (float("nan"), 0.0, 0.0), (0.5, 0.0, 0.0))
    assert not ok and "finite" in reason
    assert np.allclose(xy(world, body), (0.5, 0.0), atol=1e-4)  # nothing was touched
    # The robot still works afterwards.
    ok, reason = push(world, (0.5, 0.0, 0.0), (0.6, 0.0, 0.0))
    assert ok, reason


def test_exhausted_budget_fails_and_rises(world, monkeypatch):
    world.reset()
    monkeypatch.setattr(push_module, "MOVE_BUDGET", 50)
    ok, reason = push(world, (0.4, 0.2, 0.0), (0.6, -0.2, 0.0))  # the approach is too long
    assert not ok and reason.startswith("approach") and "budget" in reason, reason
    monkeypatch.undo()
    ok, reason = push(world, (0.4, 0.2, 0.0), (0.6, -0.2, 0.0))
    assert ok, reason


def test_world_without_robot():
    w = World(effector=None)
    try:
        assert push(w, (0.4, 0.0, 0.0), (0.6, 0.0, 0.0)) == (False, "this world has no robot")
    finally:
        w.close()


def test_ravens_model_push_moves_the_cube(world):
    from etn.bench.sim import RAVENS_PUSH_STEP, RavensModel

    world.reset()
    body = cube(world, 0.45, 0.0)
    model = RavensModel(world)
    timeout = model.push((0.45, 0.0, 0.0), (0.65, 0.0, 0.0))
    assert not timeout
    model.settle()
    x, y = xy(world, body)
    assert 0.55 < x < 0.66 and abs(y) < 0.02, (x, y)
    n_segments = int((0.2 - (END_BACK - START_BACK)) / RAVENS_PUSH_STEP)
    assert model.ik_calls >= n_segments + 3 and model.steps > 0
