"""The push primitive of sweeping-piles: a spatula blade swept along the table.

``push(world, pick=(x, y, theta), place=(x, y, theta)) -> (ok, reason)``, for a world
whose effector is the spatula (``etn.sim.spatula``). ``pick`` and ``place`` are the
start and the end of the push in world metres; their thetas are ignored, as in Ravens:
the blade is turned to face the push direction ``u = (place - pick) / |place - pick|``.

Geometry (Ravens' ``primitives.push``, google-research/ravens ``ravens/tasks/primitives.py``):
the blade sets down ``START_BACK`` behind ``pick`` (less where that would leave the
workspace) and stops ``END_BACK`` before ``place``, both along ``u``, so an object
at ``pick`` is caught by the blade and ends about ``END_BACK`` short of ``place``. The
blade's bottom edge (the tool tip) runs ``PUSH_Z`` above the table. The blade is
symmetric: of the two hand yaws that make it face ``u``, the one turning the wrist least
(within its limits) is used. A push whose blade travel would be under ``MIN_TRAVEL``
(start and end less than ``END_BACK - START_BACK`` apart) does nothing and reports
``(True, "too short to push")``.

Sequence: from where the tool is (above the last push, or home) in a straight line to
``HOVER`` above the start, turning on the way, and down to ``PUSH_Z`` (one path with a
rounded corner); the push itself, at ``PUSH_SPEED`` with an acceleration of
``PUSH_ACCEL``, about what the table's friction takes off a sliding cube, so that the
cubes stop with the blade instead of sliding on; then straight up to ``TRAVEL_Z``.

Unlike the pick-and-place, a push ends low (``TRAVEL_Z`` = 8 cm, not 0.32 m): the
heightmap camera does not see the robot anyway, and the next push starts near the
table. It is high enough that the blade's bounding box (which PyBullet grows by its
contact threshold, ``etn.sim.world.CONTACT_THRESHOLD``) clears those of cubes up to
two layers high, so cubes asleep stay asleep while the tool waits or flies over them
(see ``etn.tasks.sweeping_piles``).

Both ends are checked for reach before moving (points in the workspace need no check:
the robot reaches all of it); every motion has a step budget. An unreachable push, a
malformed action or an exhausted budget returns ``(False, reason)`` (after rising, if
the blade was down); nothing raises, nothing hangs.
"""

from __future__ import annotations

import math

import numpy as np

from etn import geometry
from etn.geometry import wrap_angle as _wrap
from etn.sim.moves import BLEND, MOVE_BUDGET, WRIST_MARGIN

#: Tool-tip height (m) of the final retreat (see the module docstring).
TRAVEL_Z = 0.08
#: Height (m) of the blade's bottom edge while pushing, and where the approach's line ends
#: above the start (high enough not to wake the cubes it flies over).
PUSH_Z = 0.002
HOVER = 0.07
#: The blade sets down this far behind the start and stops this far before the end (m).
START_BACK = 0.02
END_BACK = 0.05
#: Shortest blade travel (m) that is executed.
MIN_TRAVEL = 0.001
#: Speed (m/s) and acceleration (m/s^2) of the push; the acceleration is about the
#: deceleration of a cube sliding on the table (mu g = 0.5 * 9.8).
PUSH_SPEED = 0.9
PUSH_ACCEL = 5.0
# Wrist margin, corner radius and per-motion step budget are pick_place's (the push gets
# what its length needs at PUSH_SPEED on top of MOVE_BUDGET).


def push(world, pick, place) -> tuple[bool, str]:
    """Push from ``pick`` to ``place`` (x, y, theta; thetas ignored); see the module docstring.

    Returns:
        (ok, reason): ok with "pushed" (or "too short to push"); ok=False when a point is
        out of reach, the action is malformed or a motion ran out of its step budget.
    """
    try:
        robot, tool = world.robot, world.effector
        if robot is None or tool is None:
            return False, "this world has no robot"
        try:
            (px, py), (qx, qy) = (tuple(float(v) for v in np.ravel(a)[:2]) for a in (pick, place))
        except (TypeError, ValueError):
            return False, f"push needs (x, y, theta) start and end, got {pick!r} and {place!r}"
        if not all(math.isfinite(v) for v in (px, py, qx, qy)):
            return False, f"push start and end must be finite, got {(px, py)} and {(qx, qy)}"
        start, end = np.array([px, py]), np.array([qx, qy])
        pos0, pos1, u = push_line(start, end)
        if u is None:
            return True, "too short to push"
        yaw = hand_yaw(robot, pos0, pos1, u)
        for name, xy in (("start", pos0), ("end", pos1)):
            # The robot reaches the whole workspace (etn.sim.robot); check other points.
            if not geometry.in_workspace(xy) and not robot.reachable((xy[0], xy[1], PUSH_Z), yaw):
                return False, f"push {name} ({xy[0]:.3f}, {xy[1]:.3f}) is out of reach"
        return _execute(world, pos0, pos1, yaw)
    except Exception as err:  # a primitive never raises
        return False, f"push failed: {type(err).__name__}: {err}"


def push_line(start, end):
    """Where the blade sets down and stops for a push from ``start`` to ``end`` (xy, m), and
    the unit push direction: ``(pos0, pos1, u)``, or ``(start, start, None)`` when the
    blade would travel less than ``MIN_TRAVEL``."""
    start, end = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    d = end - start
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return start, start, None
    u = d / length
    back = min(START_BACK, _room_behind(start, u))
    travel = length - END_BACK + back
    if travel < MIN_TRAVEL:
        return start, start, None
    pos0 = start - back * u
    return pos0, pos0 + travel * u, u


def _room_behind(xy, u) -> float:
    """How far (m) one can go from ``xy`` along ``-u`` and stay in the workspace (0 if outside)."""
    room = math.inf
    for k in range(2):
        lo, hi = geometry.BOUNDS[k]
        if u[k] > 1e-12:
            room = min(room, xy[k] - lo)
        elif u[k] < -1e-12:
            room = min(room, hi - xy[k])
    return max(0.0, room)


def hand_yaw(robot, pos0, pos1, u) -> float:
    """Hand yaw making the blade face ``u``: of ``theta`` and ``theta + pi`` (the blade is
    symmetric) the one that turns the wrist (j7) least from where it is, among those
    whose j7 stays ``WRIST_MARGIN`` inside its limits along the push; else the one whose
    j7 stays nearer 0."""
    theta = math.atan2(u[1], u[0])
    turn = robot.base_heading(pos1) - robot.base_heading(pos0)  # j7 changes by this on the way
    limit = min(-robot.lower[6], robot.upper[6]) - WRIST_MARGIN
    j7_now = float(robot.joints()[6])
    options = []
    for yaw in (_wrap(theta), _wrap(theta + math.pi)):
        j7 = _wrap(robot.wrist_angle(pos0, yaw))
        extent = max(abs(j7), abs(j7 + turn))
        options.append((extent > limit, abs(j7 - j7_now) if extent <= limit else extent, yaw))
    return min(options)[2]


def _execute(world, pos0, pos1, yaw) -> tuple[bool, str]:
    robot = world.robot
    start, _, _ = robot.path_start()
    hover = max(HOVER, PUSH_Z)
    # Approach: straight to the hover point (the blade is at least HOVER high everywhere
    # on the line), then down to the table.
    points = [(pos0[0], pos0[1], hover), (pos0[0], pos0[1], PUSH_Z)]
    if start[2] < hover:  # below the hover height (not after a primitive): rise first
        points.insert(0, (start[0], start[1], hover))
    ok, reason = robot.move_path(points, [yaw] * len(points), blend=BLEND, max_steps=2 * MOVE_BUDGET)
    if not ok:
        return _fail(robot, f"approach: {reason}")
    length = float(np.linalg.norm(np.asarray(pos1) - np.asarray(pos0)))
    budget = MOVE_BUDGET + int(world.hz * length / PUSH_SPEED)
    ok, reason = robot.move_tip((pos1[0], pos1[1], PUSH_Z), yaw, speed=PUSH_SPEED, accel=PUSH_ACCEL,
                                max_steps=budget)
    if not ok:
        return _fail(robot, f"push: {reason}")
    ok, reason = robot.move_tip((pos1[0], pos1[1], TRAVEL_Z), yaw, max_steps=MOVE_BUDGET)
    if not ok:
        return False, f"retreat: {reason}"
    return True, "pushed"


def _fail(robot, reason: str) -> tuple[bool, str]:
    """Rise straight up to TRAVEL_Z if below it (best effort) and report ``reason``."""
    tip, yaw, _ = robot.tip_pose()
    if tip[2] < TRAVEL_Z - 1e-3:
        robot.move_tip((tip[0], tip[1], TRAVEL_Z), yaw, max_steps=MOVE_BUDGET)
    return False, reason

