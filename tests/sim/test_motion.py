"""Kinematic model, paths and their timing, and the physical limits of the arm's motions."""

import math

import numpy as np
import pybullet
import pytest

from etn.sim import World
from etn.sim.motion import YAW_SCALE, Path, time_scale
from etn.sim.robot import ACCEL, FORCES, SPEED, YAW_SPEED

DT = 1.0 / 480


@pytest.fixture(scope="module")
def world():
    w = World()
    yield w
    w.close()


def test_numpy_kinematics_match_pybullet(world):
    kin, robot = world.robot.kin, world.robot
    q = np.random.default_rng(0).uniform(kin.lower, kin.upper, (12, 7))
    pos, rot, jac = kin.fk_batch(q, jacobian=True)
    zeros = [0.0] * kin.n_dof
    for i in range(len(q)):
        ref_pos, ref_rot = kin.fk_bullet(q[i])
        assert np.abs(pos[i] - ref_pos).max() < 1e-6 and np.abs(rot[i] - ref_rot).max() < 1e-6
        lin, ang = pybullet.calculateJacobian(kin.body, kin.link, [0, 0, 0], list(q[i]) + zeros[7:], zeros,
                                              zeros, physicsClientId=kin.p._client)
        assert np.abs(jac[i, :3] - np.array(lin)[:, :7]).max() < 1e-6
        assert np.abs(jac[i, 3:] - np.array(ang)[:, :7]).max() < 1e-6
    # ... and the simulated arm itself (the model is built from the IK copy).
    robot.set_joints(q[0])
    state = world.p.getLinkState(robot.body, 8, computeForwardKinematics=True)
    assert np.abs(np.array(state[4]) - pos[0]).max() < 1e-6
    world.reset()


def test_refine_solves_a_batch_exactly(world):
    kin = world.robot.kin
    rng = np.random.default_rng(1)
    q_true = np.clip(world.robot.joints() + rng.normal(0, 0.3, (50, 7)), kin.lower + 0.05, kin.upper - 0.05)
    pos, rot = kin.fk_batch(q_true)
    q, ok = kin.refine(pos, rot, q_true + rng.normal(0, 0.01, q_true.shape))
    assert ok.all()
    got_pos, got_rot = kin.fk_batch(q)
    assert np.abs(got_pos - pos).max() < 2e-6 and np.abs(got_rot - rot).max() < 2e-5


def _polyline_distance(points, segments) -> np.ndarray:
    """Distance of each point (N, d) to the polyline through ``segments`` (K, d)."""
    best = np.full(len(points), np.inf)
    for a, b in zip(segments[:-1], segments[1:]):
        d = b - a
        t = np.clip(((points - a) @ d) / max(d @ d, 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * d), axis=1))
    return best


def test_path_rounds_its_corners_within_the_blend():
    corners = np.array([[0.4, 0.1, 0.04, 0.0], [0.4, 0.1, 0.12, 0.0], [0.6, -0.2, 0.12, YAW_SCALE * 1.5],
                        [0.6, -0.2, 0.05, YAW_SCALE * 1.5], [0.6, -0.2, 0.0, YAW_SCALE * 1.5]])
    path = Path(corners, blend=0.02)
    assert np.all(np.diff(path.s) > 0) and path.s[0] == 0 and path.s[-1] == pytest.approx(path.length)
    np.testing.assert_allclose(path.x[0], corners[0])
    np.testing.assert_allclose(path.x[-1], corners[-1], atol=1e-12)
    # Each corner is cut by at most the blend, the tangent turns smoothly.
    assert _polyline_distance(path.x, corners).max() < 0.02
    for corner in corners[1:3]:
        assert np.linalg.norm(path.x - corner, axis=1).min() > 1e-3  # the arcs cut the corners
    assert np.abs(np.linalg.norm(path.tangent, axis=1) - 1).max() < 1e-9
    assert np.abs(np.diff(path.tangent, axis=0)).max() < 0.1
    assert np.all(np.diff(path.corner_s) > 0)
    # A collinear corner (the next to last) is not rounded: the path goes through it.
    assert np.linalg.norm(path.x - corners[3], axis=1).min() < 1e-12


def test_time_scale_respects_its_limits():
    corners = np.array([[0.4, 0.1, 0.04, 0.0], [0.4, 0.1, 0.12, 0.0], [0.6, -0.2, 0.12, YAW_SCALE * 1.5],
                        [0.6, -0.2, 0.03, YAW_SCALE * 1.5]])
    path = Path(corners, blend=0.02)
    slow = np.where(path.s > path.corner_s[2] + 0.05, 0.1, np.inf)  # a slow zone at the end
    s = time_scale(path, DT, SPEED, ACCEL, YAW_SPEED, 30.0, cap=slow)
    assert s[-1] == pytest.approx(path.length) and np.all(np.diff(s) >= 0)
    x = np.vstack([corners[:1], path.at(s)])
    v = np.diff(x, axis=0) / DT
    lin, yaw = np.linalg.norm(v[:, :3], axis=1), np.abs(v[:, 3]) / YAW_SCALE
    assert lin.max() <= SPEED * 1.01 and yaw.max() <= YAW_SPEED * 1.01
    assert lin.max() > 0.5 * SPEED  # and it does go fast
    acc = np.linalg.norm(np.diff(v[:, :3], axis=0), axis=1) / DT
    assert acc.max() <= ACCEL * 1.15  # discretisation of the arcs' centripetal part
    assert lin[0] * DT < 1e-4 and lin[-1] * DT < 1e-4  # starts and ends at rest
    in_slow = s > path.corner_s[2] + 0.05 + 1e-3
    assert in_slow.sum() > 50 and lin[in_slow].max() <= 0.1 * 1.01


def test_free_motions_keep_joint_speeds_and_torques_within_limits(world):
    world.reset()
    robot, cid = world.robot, world.p._client
    record = []

    def log():
        states = pybullet.getJointStates(robot.body, range(7), physicsClientId=cid)
        record.append(([s[1] for s in states], [s[3] for s in states]))
        return False

    moves = [((0.25, -0.5, 0.05), 0.0), ((0.75, 0.5, 0.3), 2.0), ((0.25, 0.5, 0.02), -1.0),
             ((0.75, -0.5, 0.1), 1.5), ((0.5, 0.0, 0.32), 0.0), ((0.26, 0.0, 0.0), 3.0)]
    for target, yaw in moves:
        ok, reason = robot.move_tip(target, yaw, until=log)
        assert ok and reason == "arrived", reason
        tip, tip_yaw, tilt = robot.tip_pose()
        assert np.linalg.norm(tip - target) < 0.002 and tilt < 0.01
    ok, reason = robot.move_path([(0.3, 0.4, 0.1), (0.3, 0.4, 0.2), (0.7, -0.4, 0.2), (0.7, -0.4, 0.05)],
                                 [0.0, 0.0, 2.5, 2.5], blend=0.02, until=log)
    assert ok and reason == "arrived", reason
    speed = np.abs([r[0] for r in record]) / robot.kin.max_velocity
    torque = np.abs([r[1] for r in record]) / np.array(FORCES)
    assert speed.max() < 1.05  # planned at 95 % of the URDF's limits; tracking adds a little
    assert torque.max() < 0.99  # the motors never saturate


def test_tracking_of_a_fast_move(world):
    world.reset()
    robot = world.robot
    commanded, errors = [], []
    command = robot._command

    def record_command(q, qd):
        commanded.append(np.array(q))
        command(q, qd)

    def log():  # after each step: the tool against where the last command puts it
        pos, rot = robot.kin.fk(commanded[-1])
        errors.append(np.linalg.norm(robot.tip_pose()[0] - (pos + rot[:, 2] * robot.tool_length)))
        return False

    robot._command = record_command
    try:
        ok, _ = robot.move_tip((0.7, 0.3, 0.1), 1.0, until=log)
    finally:
        del robot._command
    assert ok and len(errors) > 100
    # The tool follows the commanded waypoints to a fraction of a millimetre at up to 1.5 m/s.
    assert max(errors) < 3e-4 and np.mean(errors) < 1e-4


def test_move_path_unreachable_waypoint_fails_before_moving(world):
    world.reset()
    steps = world.steps
    ok, reason = world.robot.move_path([(0.5, 0.0, 0.2), (1.4, 0.0, 0.2)], [0.0, 0.0])
    assert not ok and "reach" in reason
    assert world.steps == steps


def test_turns_go_through_the_wrist_the_planned_way(world):
    """A turn near pi: the wrist goes the way the plan says, never into its limit."""
    world.reset()
    robot = world.robot
    for yaw in (math.pi * 0.95, -math.pi * 0.9, 0.3):
        ok, reason = robot.move_tip((0.55, 0.2, 0.15), yaw)
        assert ok and reason == "arrived", reason
        assert abs(robot.joints()[6]) < robot.upper[6] - 0.05


@pytest.mark.parametrize("length", [1e-7, 1e-5, 1e-4, 5e-4])
def test_time_scale_of_a_path_shorter_than_one_sample_is_short(length):
    # Both ends at rest in a single interval: it once took ~2 ds / 1e-9 s (96 M samples for 0.1 mm).
    path = Path(np.array([[0.5, 0.0, 0.2, 0.0], [0.5 + length, 0.0, 0.2, 0.0]]))
    s = time_scale(path, DT, SPEED, ACCEL, YAW_SPEED, 30.0)
    assert len(s) <= 1 + 2 * np.sqrt(length / ACCEL) / DT + 1
    assert s[-1] == pytest.approx(path.length) and np.all(np.diff(s) >= 0)
    v = np.diff(np.concatenate([[0.0], s])) / DT
    assert v.max() <= SPEED
