"""Parallel-jaw gripper: gear, grasp check, no slip in the grip, grasp_place, resets."""

import math

import numpy as np
import pytest

from etn.sim import World, box
from etn.sim import grasp as grasp_module
from etn.sim.grasp import grasp_place, plan_grasp
from etn.sim.moves import TRAVEL_Z


@pytest.fixture(scope="module")
def world():
    w = World(effector="gripper")
    yield w
    w.close()


def _yaw(world, body):
    return world.p.getEulerFromQuaternion(world.pose(body)[1])[2]


def _angle_diff(a, b, period=2 * math.pi):
    return abs((a - b + period / 2) % period - period / 2)


def _descend_around(world, xy, yaw):
    """Put the open fingers around whatever is at ``xy`` (as grasp_place does)."""
    plan = plan_grasp(world, xy, yaw)
    ok, reason = grasp_module._approach(world, xy, yaw, plan)
    assert ok, reason
    return plan


def test_effector_setup(world):
    world.reset()
    grip, robot = world.effector, world.robot
    assert robot.tool_length == pytest.approx(grip.tool_length)
    # The gear is the effector's only constraint and survives resets; fingers closed at rest.
    assert world.p.getNumConstraints() == 1 and grip.constraints() == [grip.gear]
    assert grip.finger_joints() == (0.0, 0.0) and grip.held_id is None


def test_gear_keeps_fingers_symmetric(world):
    world.reset()
    grip, p, body = world.effector, world.p, world.robot.body
    # Drive only the first finger: the gear drags the second one along.
    p.setJointMotorControl2(body, 9, p.POSITION_CONTROL, targetPosition=0.04, force=grip.GRIP_FORCE,
                            maxVelocity=grip.FINGER_SPEED)
    p.setJointMotorControl2(body, 10, p.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0)
    gaps = []
    for _ in range(200):
        world.step()
        q9, q10 = grip.finger_joints()
        gaps.append(abs(q9 - q10))
    assert q9 == pytest.approx(0.04, abs=1e-3) and max(gaps) < 5e-4
    # Closing on a block 1 cm off the fingers' centre: both fingers meet it, equally open.
    world.reset()
    block = box(world, (0.02, 0.02, 0.02), (0.5, 0.01))
    world.settle()
    _descend_around(world, (0.5, 0.0), 0.0)
    assert grip.activate() and grip.held_id == block
    q9, q10 = grip.finger_joints()
    assert abs(q9 - q10) < 5e-4 and (q9 + q10) / 2 == pytest.approx(0.02, abs=1.5e-3)


def test_grasp_check(world):
    grip = world.effector
    # Nothing between the fingers: they close fully, no grasp.
    world.reset()
    _descend_around(world, (0.5, 0.1), 0.3)
    assert not grip.activate() and not grip.check_grasp() and grip.held_id is None
    assert grip.opening() < grip.MIN_HELD_OPENING
    # A block: held by both fingers, not fully closed.
    world.reset()
    block = box(world, (0.02, 0.02, 0.02), (0.5, 0.1), yaw=0.3)
    world.settle()
    _descend_around(world, (0.5, 0.1), 0.3)
    assert grip.activate() and grip.check_grasp() and grip.held_id == block
    assert grip.opening() == pytest.approx(0.02, abs=1.5e-3)
    grip.release()
    grip.move_fingers(grip.target_opening)
    assert not grip.check_grasp() and grip.gripped_body() is None
    # A fixed body between the fingers is touched but not held.
    world.reset()
    box(world, (0.02, 0.02, 0.02), (0.5, 0.1), yaw=0.3, fixed=True)
    _descend_around(world, (0.5, 0.1), 0.3)
    assert not grip.activate() and not grip.check_grasp()


def test_held_box_does_not_slip_over_a_place_motion(world, monkeypatch):
    """A 4 x 6 x 4 cm box keeps its pose relative to the hand within 2 mm (and 1 degree)
    from the lift to the release of a long, turning place motion."""
    world.reset()
    block = box(world, (0.02, 0.03, 0.02), (0.3, -0.35), yaw=0.5)
    world.settle()
    p, grip, hand = world.p, world.effector, world.robot.body
    relative = []
    detect = grip.detect_contact

    def recording():  # the carry's contact check runs after every simulation step
        if grip.held_id is None:  # the approach's check
            return detect()
        state = p.getLinkState(hand, 8, computeForwardKinematics=True)
        inv = p.invertTransform(state[4], state[5])
        pos, orn = p.multiplyTransforms(*inv, *p.getBasePositionAndOrientation(block))
        relative.append((np.array(pos), np.array(orn)))
        return detect()

    monkeypatch.setattr(grip, "detect_contact", recording)
    ok, reason = grasp_place(world, (0.3, -0.35, 0.5), (0.7, 0.4, 0.5 + 2.5))
    monkeypatch.undo()
    assert ok and reason == "placed", reason
    assert len(relative) > 300
    pos0, orn0 = relative[0]
    slip = max(np.linalg.norm(pos - pos0) for pos, _ in relative)
    turn = max(2 * math.acos(min(1.0, abs(float(np.dot(orn, orn0))))) for _, orn in relative)
    print(f"slip {slip * 1000:.2f} mm, {math.degrees(turn):.2f} deg")
    assert slip < 0.002 and turn < math.radians(1)
    world.settle()
    pos, _ = world.pose(block)
    assert np.linalg.norm(pos[:2] - [0.7, 0.4]) < 0.005 and abs(pos[2] - 0.02) < 1e-3
    assert _angle_diff(_yaw(world, block), 0.5 + 2.5, math.pi) < math.radians(3)


def test_grasp_place_moves_turns_and_stacks(world):
    world.reset()
    a = box(world, (0.02, 0.02, 0.02), (0.4, 0.2), yaw=0.2)
    b = box(world, (0.02, 0.02, 0.02), (0.6, -0.3))
    assert world.settle()
    steps0 = world.steps
    ok, reason = grasp_place(world, (0.4, 0.2, 0.2), (0.6, -0.3, 0.2 + math.pi / 2 - 0.2))
    assert ok and reason == "placed", reason
    assert world.steps - steps0 < 2500
    assert world.settle()
    pos, _ = world.pose(a)
    assert np.linalg.norm(pos[:2] - [0.6, -0.3]) < 0.003 and abs(pos[2] - 0.06) < 2e-3  # on b
    assert _angle_diff(_yaw(world, a), math.pi / 2, math.pi / 2) < math.radians(3)
    assert np.linalg.norm(world.pose(b)[0][:2] - [0.6, -0.3]) < 1e-3  # b did not move
    assert not world.effector.check_grasp()
    assert world.robot.tip_pose()[0][2] > TRAVEL_Z - 0.005


def test_empty_and_impossible(world):
    world.reset()
    ok, reason = grasp_place(world, (0.5, 0.0, 0.0), (0.6, 0.0, 0.0))
    assert ok and reason == "nothing grasped"
    block = box(world, (0.02, 0.02, 0.02), (0.5, 0.0))
    assert world.settle()
    steps0 = world.steps
    ok, reason = grasp_place(world, (0.5, 0.0, 0.0), (1.5, 0.0, 0.0))
    assert not ok and "out of reach" in reason
    assert world.steps == steps0  # checked before moving
    np.testing.assert_allclose(world.pose(block)[0][:2], [0.5, 0.0], atol=1e-4)


def test_reset_replays_gripper_episode(world):
    """A reused gripper world replays an episode like a fresh one (to 0.1 mm; the finger
    contacts make it not bit-for-bit)."""

    def episode(w):
        w.reset()
        block = box(w, (0.02, 0.02, 0.02), (0.45, 0.2), yaw=0.4)
        w.settle()
        ok, reason = grasp_place(w, (0.45, 0.2, 0.4), (0.6, -0.25, -0.8))
        assert ok and reason == "placed", reason
        w.settle()
        return w.steps, w.pose(block)[0]

    first = episode(world)
    fresh = World(effector="gripper")
    try:
        second = episode(fresh)
    finally:
        fresh.close()
    assert abs(first[0] - second[0]) <= 2 and np.abs(first[1] - second[1]).max() < 1e-4
