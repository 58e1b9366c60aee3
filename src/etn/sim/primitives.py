"""Motion primitives: the Ravens pick-and-place with a suction cup.

``pick_place(world, pick=(x, y, theta), place=(x, y, theta)) -> (ok, reason)``
(also ``World.pick_place``). Positions are world metres, angles radians.
Heights are not part of the action: both descents stop on contact, as in
Ravens, where the z of the poses only sets where the descents start.

Sequence
--------
1. Move at ``TRAVEL_Z`` (tool-tip height, above the camera's 0.28 m near plane)
   above the pick with the pick's tool yaw.
2. Descend until the cup touches something: fast down to ``APPROACH`` m above
   the highest surface a ray test finds under the cup, then slowly.
3. Suction on, lift back to ``TRAVEL_Z``. If nothing was grasped (empty table,
   a fixed body), release and stop there: ``(True, "nothing grasped")``.
4. Move above the place with the place's tool yaw, so the object turns by
   ``place.theta - pick.theta``; descend until the *held object* touches
   something (fast to just above the highest surface under its footprint, then
   slowly, down to the table if need be: into a fixture, for instance),
   release and rise back to ``TRAVEL_Z``, where the robot is out of view.

Yaw: the cup is round, so only the yaw *change* matters. Both hand yaws are
shifted by one common offset that centres the wrist joint (j7) between its
limits for the two poses, which keeps any turn in [-pi, pi) reachable.

Reachability of the pick and place (at table and travel height) is checked
before moving. Every motion has a step budget; running out of it, or an
unreachable pose, returns ``(False, reason)`` after releasing and rising. Nothing raises, nothing
hangs. On success the reason says what happened ("placed", "nothing grasped",
"dropped").
"""

from __future__ import annotations

import math

import numpy as np

#: Tool-tip height of transfers and of the final retreat (m); the robot is then
#: entirely above the heightmap's near plane at 0.28 m.
TRAVEL_Z = 0.32
#: Speeds (m/s): transfers, fast approach, final slow contact search, lifts.
TRANSFER_SPEED = 1.0
APPROACH_SPEED = 1.0
CONTACT_SPEED = 0.1
LIFT_SPEED = 1.0
#: The fast approach ends this far (m) above the highest surface found below.
APPROACH = 0.01
#: The slow contact search goes at most this far (m) below the table.
OVERSHOOT = 0.02
#: Step budget of one motion (at 480 Hz: 2.5 s of simulated time).
MOVE_BUDGET = 1200


def pick_place(world, pick, place) -> tuple[bool, str]:
    """Pick at ``pick`` = (x, y, theta) and place at ``place`` = (x, y, theta); see module docstring.

    Returns:
        (ok, reason). ok=False means a motion failed (unreachable target or
        step budget exhausted); the held object, if any, is released first.
    """
    robot, cup = world.robot, world.effector
    if robot is None or cup is None:
        return False, "this world has no robot"
    (px, py, ptheta), (qx, qy, qtheta) = _pose(pick), _pose(place)
    pick_yaw, place_yaw = _hand_yaws(robot, (px, py), ptheta, (qx, qy), qtheta)
    # Check both columns (table to travel height) before moving, so that an
    # unreachable place never leaves an object dropped mid-air.
    for name, (x, y, yaw) in (("pick", (px, py, pick_yaw)), ("place", (qx, qy, place_yaw))):
        for z in (0.0, TRAVEL_Z):
            if not robot.reachable((x, y, z), yaw):
                return False, f"{name} ({x:.3f}, {y:.3f}) at tool height {z:.2f} m is out of reach"

    def fail(reason: str) -> tuple[bool, str]:
        cup.release()
        _retreat(robot)
        return False, reason

    ok, reason = robot.move_tip((px, py, TRAVEL_Z), pick_yaw, speed=TRANSFER_SPEED,
                                max_steps=MOVE_BUDGET)
    if ok:
        ok, reason = _descend(world, (px, py), pick_yaw, hang=0.0)
    if not ok:
        return fail(f"pick: {reason}")
    cup.activate()
    ok, reason = robot.move_tip((px, py, TRAVEL_Z), pick_yaw, speed=LIFT_SPEED, max_steps=MOVE_BUDGET)
    if not ok:
        return fail(f"lift: {reason}")
    if not cup.check_grasp():
        cup.release()
        return True, "nothing grasped"

    ok, reason = robot.move_tip((qx, qy, TRAVEL_Z), place_yaw, speed=TRANSFER_SPEED,
                                max_steps=MOVE_BUDGET)
    if not ok:
        return fail(f"transfer: {reason}")
    ok, reason = _descend(world, (qx, qy), place_yaw, hang=cup.held_bottom_below_tip())
    if not ok:
        return fail(f"place: {reason}")
    cup.release()
    ok, reason = robot.move_tip((qx, qy, TRAVEL_Z), place_yaw, speed=LIFT_SPEED, max_steps=MOVE_BUDGET)
    if not ok:
        return False, f"retreat: {reason}"
    return True, "placed"


def _retreat(robot) -> None:
    """Rise straight up to TRAVEL_Z (best effort, used after a failure)."""
    tip, yaw, _ = robot.tip_pose()
    robot.move_tip((tip[0], tip[1], max(TRAVEL_Z, tip[2])), yaw, speed=LIFT_SPEED,
                   max_steps=MOVE_BUDGET)


def _wrap(a: float) -> float:
    return (float(a) + math.pi) % (2.0 * math.pi) - math.pi


def _pose(action) -> tuple[float, float, float]:
    x, y, theta = (float(v) for v in action)
    return x, y, theta


def _hand_yaws(robot, pick_xy, pick_theta, place_xy, place_theta) -> tuple[float, float]:
    """Hand yaws for the pick and the place: their difference is the commanded turn
    (wrapped to [-pi, pi)), their common offset centres the wrist joint j7 between its limits."""
    turn = _wrap(place_theta - pick_theta)
    # wrist_angle is linear in yaw: j7 = heading + pi/4 - yaw. Choose the pick yaw
    # so that j7(pick) + j7(place) = 0.
    j7_sum_at_zero = robot.wrist_angle(pick_xy, 0.0) + robot.wrist_angle(place_xy, turn)
    pick_yaw = _wrap(0.5 * j7_sum_at_zero)
    return pick_yaw, pick_yaw + turn


def _surface_height(world, xy, half_size: float, below: float) -> float:
    """Highest surface (m) under a square of half-width ``half_size`` at ``xy``, by ray tests from
    height ``below`` down to the table (robot and held bodies are skipped); 0 for the bare table."""
    p = world.p
    offsets = np.linspace(-half_size, half_size, 3) if half_size > 0 else [0.0]
    starts, ends = [], []
    for dx in offsets:
        for dy in offsets:
            starts.append([xy[0] + dx, xy[1] + dy, below])
            ends.append([xy[0] + dx, xy[1] + dy, -0.01])
    skip = {world.robot.body, world.effector.cup, getattr(world.effector, "held_id", None)}
    top = 0.0
    for hit in p.rayTestBatch(starts, ends):
        if hit[0] >= 0 and hit[0] not in skip:
            top = max(top, hit[3][2])
    return top


def _descend(world, xy, yaw: float, hang: float) -> tuple[bool, str]:
    """Lower the tool at ``xy`` until contact (of the cup, or of the held object hanging
    ``hang`` m below the tip). Fast to just above the surfaces found below, then slowly."""
    robot, cup = world.robot, world.effector
    half = 0.0
    if cup.held_id is not None:
        lo, hi = world.p.getAABB(cup.held_id)
        half = 0.5 * max(hi[0] - lo[0], hi[1] - lo[1])
    tip_z = robot.tip_pose()[0][2]
    surface = _surface_height(world, xy, half, below=tip_z - hang - 1e-3)
    approach_z = min(tip_z, surface + hang + APPROACH)
    ok, reason = robot.move_tip((xy[0], xy[1], approach_z), yaw, speed=APPROACH_SPEED,
                                max_steps=MOVE_BUDGET, until=cup.detect_contact)
    if not ok or reason == "stopped":
        return ok, reason
    # Down to the table, not just below the surface found: a held block may have to
    # go into a fixture whose walls are what the rays hit.
    bottom = hang - OVERSHOOT
    ok, reason = robot.move_tip((xy[0], xy[1], bottom), yaw, speed=CONTACT_SPEED,
                                max_steps=MOVE_BUDGET, until=cup.detect_contact)
    if ok and reason != "stopped":
        return False, f"no contact down to tool height {bottom:.3f} m"
    return ok, reason
