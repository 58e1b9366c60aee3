"""Pick-and-place with the parallel-jaw gripper (``etn.sim.gripper.ParallelGripper``).

``grasp_place(world, pick=(x, y, theta), place=(x, y, theta)) -> (ok, reason)``, the
primitive of the ``*-gripper`` tasks (``task.primitive = "etn.sim.grasp:grasp_place"``).
``theta`` is the hand yaw (``etn.sim.robot``); the fingers close along the hand's y axis,
the world direction ``theta + pi/2``. The gripper is bilaterally symmetric, so the
primitive may turn both yaws by pi (whichever suits the wrist); the object turns by
``place.theta - pick.theta``.

Sequence
--------
1. Grasp plan, from ray tests at the pick (what a depth camera sees): the object's top
   under the pick point; the fingertips are to go ``GRASP_DEPTH`` below it (but at least
   ``FLOOR_CLEARANCE`` above whatever lies under the open fingers or the palm, the table
   included); the fingers open ``OPEN_MARGIN`` wider than the object's extent along the
   closing line at that height (at most fully open). See :func:`plan_grasp`.
2. Approach: open the fingers while travelling (at the lowest safe height, as the suction
   primitive) to ``APPROACH_GAP`` above the top, wait until they are open, then descend
   at ``CONTACT_SPEED`` to the grasp height (stopping early if a finger touches something).
3. Close: the fingers squeeze until they stall. If no rigid body is between both fingers
   (:meth:`ParallelGripper.check_grasp`), open, rise to ``TRAVEL_Z``:
   ``(True, "nothing grasped")``.
4. Carry (``etn.sim.moves.carry``): lift, transfer turning the object, and lower it
   until it (or the gripper) touches something, the fingertips never below ``FLOOR_CLEARANCE``
   above what lies under the closed fingers or the palm at the place (over a fixture's
   walls, the object is let go from there and drops in). Transfer heights keep the whole
   hand's reach (:func:`tool_reach`) clear; accelerations are ``CARRY_MOTION``'s.
5. Release: if the object touched its support, set it down (``SET_DOWN`` lower, never
   below the floor); open the fingers 1 cm, then rise straight up to ``TRAVEL_Z``.

Every motion has a step budget; an unreachable pose or a timed-out motion returns
``(False, reason)`` after letting go and rising. Nothing raises, nothing hangs.
"""

from __future__ import annotations

import math

import numpy as np

from etn.sim.gripper import (FINGER_HALF_WIDTH, FINGER_THICKNESS, MAX_OPENING, PAD_OFFSET, PALM_HALF,
                             PALM_HEIGHT, ParallelGripper)
from etn.geometry import wrap_angle as _wrap
from etn.sim.moves import (BLEND, CONTACT_SPEED, MOVE_BUDGET, REACH_MARGIN, TRAVEL_Z, WRIST_MARGIN, carry,
                           column_path, disc, retreat, surfaces, travel_height)

#: Fingertips go this far (m) below the object's top.
GRASP_DEPTH = 0.02
#: ... but stay this far (m) above whatever lies under the fingers (the table included).
FLOOR_CLEARANCE = 0.003
#: The fingers open this much (m, each side) wider than the object's extent.
OPEN_MARGIN = 0.008
#: The descent around the object starts this far (m) above its top (or what lies under the fingers).
APPROACH_GAP = 0.01
#: Once the carried object touches its support, the hand goes this much (m) lower, at this
#: speed (m/s), before the fingers open: pressed onto its support, the object stays put.
#: Opened with the object barely touching (or just above) it, one finger was seen to drag
#: the object up to 1 cm along as they parted.
SET_DOWN, SET_DOWN_SPEED = 0.003, 0.05
#: Radius (m) of the disc under the pick point whose highest surface is the object's top.
TOP_RADIUS = 0.004
#: Spacing (m) of the rays along the closing line that find the object's extent, and
#: how far out they look.
EDGE_SPACING = 0.002
#: Motion limits of the carry (``etn.sim.robot.Panda.move_path``): gentler than the
#: suction's, so that the arm, stretched towards the workspace's far side, follows its
#: path to the millimetre while a gripped object hangs between neighbours.
CARRY_MOTION = {"accel": 6.0}
#: Spacing (m) of the ray grid under each finger.
FINGER_SPACING = 0.005


def closing_direction(yaw: float) -> np.ndarray:
    """Unit world xy vector along which the fingers close for hand yaw ``yaw``."""
    return np.array([-math.sin(yaw), math.cos(yaw)])


def finger_points(xy, yaw: float, opening: float) -> np.ndarray:
    """World xy points (N, 2) covering both fingers' footprints (lowest few cm) for the
    tool axis at ``xy``, hand yaw ``yaw`` and joint opening ``opening`` (m)."""
    inner = opening + PAD_OFFSET
    nx = max(2, int(math.ceil(2 * FINGER_HALF_WIDTH / FINGER_SPACING)) + 1)
    ny = max(2, int(math.ceil(FINGER_THICKNESS / FINGER_SPACING)) + 1)
    gx, gy = np.meshgrid(np.linspace(-FINGER_HALF_WIDTH, FINGER_HALF_WIDTH, nx),
                         np.linspace(inner, inner + FINGER_THICKNESS, ny))
    local = np.stack([gx.ravel(), gy.ravel()], axis=1)
    local = np.concatenate([local, local * [1.0, -1.0]])
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(xy, dtype=np.float64)


def palm_points(xy, yaw: float) -> np.ndarray:
    """World xy points (N, 2) covering the palm's footprint (PALM_HEIGHT above the tips)."""
    hx, hy = PALM_HALF
    gx, gy = np.meshgrid(np.linspace(-hx, hx, 7), np.linspace(-hy, hy, 27))
    local = np.stack([gx.ravel(), gy.ravel()], axis=1)
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(xy, dtype=np.float64)


def tool_floor(heights, xy, yaw: float, opening: float) -> float:
    """Lowest fingertip height (m) at which neither the fingers (at ``opening``) nor the palm
    sink into the surfaces ``heights(points (N, 2)) -> (N,)`` below them."""
    fingers = float(np.max(heights(finger_points(xy, yaw, opening))))
    palm = float(np.max(heights(palm_points(xy, yaw)))) - PALM_HEIGHT
    return max(fingers, palm)


def tool_reach(opening: float) -> float:
    """How far (m) the fingers at ``opening`` and the palm reach from the tool axis (plus a margin)."""
    fingers = math.hypot(opening + PAD_OFFSET + FINGER_THICKNESS, FINGER_HALF_WIDTH)
    return max(fingers, math.hypot(*PALM_HALF)) + REACH_MARGIN


def plan_grasp(world, xy, yaw: float) -> dict:
    """Where the fingers go for a grasp at ``xy`` with hand yaw ``yaw``, from ray tests.

    Returns a dict: ``top`` (m, the highest surface under the pick point), ``depth_z`` (the
    fingertip height GRASP_DEPTH below it, at least FLOOR_CLEARANCE above the table),
    ``opening`` (joint opening, m: the object's extent along the closing line at
    ``depth_z`` plus OPEN_MARGIN, at most fully open), ``floor`` (the lowest fingertip height
    at which the open fingers and the palm touch nothing, :func:`tool_floor`) and ``tip_z``
    (the fingertip height the grasp uses: ``depth_z``, or higher if something under the
    fingers is in the way).
    """
    xy = np.asarray(xy, dtype=np.float64)
    top = float(surfaces(world, disc(xy, TOP_RADIUS), top=TRAVEL_Z).max())
    depth_z = max(top - GRASP_DEPTH, FLOOR_CLEARANCE)
    # The object's extent along the closing line: out to where the surface drops below depth_z.
    reach = MAX_OPENING + PAD_OFFSET
    s = np.arange(EDGE_SPACING, reach + EDGE_SPACING, EDGE_SPACING)
    d = closing_direction(yaw)
    line = np.concatenate([xy + s[:, None] * d, xy - s[:, None] * d])
    heights = surfaces(world, line, top=TRAVEL_Z).reshape(2, -1)
    extent = 0.0
    for side in heights:
        low = np.flatnonzero(side < depth_z)
        extent = max(extent, float(s[low[0]]) if len(low) else reach)
    opening = float(np.clip(extent - PAD_OFFSET + OPEN_MARGIN, 0.0, MAX_OPENING))
    floor = tool_floor(lambda pts: surfaces(world, pts, top=TRAVEL_Z), xy, yaw, opening)
    return {"top": top, "depth_z": depth_z, "opening": opening, "floor": floor,
            "tip_z": max(depth_z, floor + FLOOR_CLEARANCE)}


def gripper_yaws(robot, pick_xy, pick_theta: float, place_xy, place_theta: float) -> tuple[float, float]:
    """Hand yaws (pick, place) for gripper yaws ``pick_theta``, ``place_theta``.

    The pick yaw is ``pick_theta`` or ``pick_theta + pi`` (the same grasp) and the place
    yaw the pick yaw plus the commanded turn (mod 2 pi), chosen so that the wrist joint
    stays within its limits (less WRIST_MARGIN) at both poses, turning as little as possible.
    """
    lo, hi = robot.lower[6] + WRIST_MARGIN, robot.upper[6] - WRIST_MARGIN
    base = _wrap(place_theta - pick_theta)
    j7_now = float(robot.joints()[6])
    heading_change = robot.base_heading(place_xy) - robot.base_heading(pick_xy)
    best, fallback = None, None
    for flip in (0.0, math.pi):
        pick_yaw = _wrap(pick_theta + flip)
        j7_pick = _wrap(robot.wrist_angle(pick_xy, pick_yaw))
        for turn in (base, base - 2 * math.pi, base + 2 * math.pi):
            j7_place = j7_pick + heading_change - turn  # the wrist turns continuously
            cost = abs(j7_pick - j7_now) + abs(j7_place - j7_pick)
            excess = max(0.0, lo - j7_pick, j7_pick - hi, lo - j7_place, j7_place - hi)
            if excess == 0.0 and (best is None or cost < best[0]):
                best = (cost, pick_yaw, turn)
            if fallback is None or excess < fallback[0]:
                fallback = (excess, pick_yaw, turn)
    _, pick_yaw, turn = best if best is not None else fallback
    return pick_yaw, pick_yaw + turn


def grasp_place(world, pick, place) -> tuple[bool, str]:
    """Grasp at ``pick`` = (x, y, theta) and place at ``place`` = (x, y, theta); see the module docstring."""
    robot, grip = world.robot, world.effector
    if robot is None or not isinstance(grip, ParallelGripper):
        return False, "this world has no parallel-jaw gripper"
    (px, py, ptheta), (qx, qy, qtheta) = (tuple(float(v) for v in a) for a in (pick, place))
    pick_yaw, place_yaw = gripper_yaws(robot, (px, py), ptheta, (qx, qy), qtheta)
    for name, (x, y, yaw) in (("pick", (px, py, pick_yaw)), ("place", (qx, qy, place_yaw))):
        for z in (0.0, TRAVEL_Z):
            if not robot.reachable((x, y, z), yaw):
                return False, f"{name} ({x:.3f}, {y:.3f}) at tool height {z:.2f} m is out of reach"

    def let_go_and_rise(reason: str, ok: bool = False) -> tuple[bool, str]:
        grip.release()
        grip.move_fingers(grip.target_opening)
        retreat(robot)
        return ok, reason

    plan = plan_grasp(world, (px, py), pick_yaw)
    ok, reason = _approach(world, (px, py), pick_yaw, plan)
    if not ok:
        return let_go_and_rise(f"pick: {reason}")
    if not grip.activate():
        grip.release(plan["opening"])
        grip.move_fingers(plan["opening"])
        ok, reason = robot.move_tip((px, py, TRAVEL_Z), pick_yaw, max_steps=MOVE_BUDGET)
        return (True, "nothing grasped") if ok else (False, f"lift: {reason}")
    opening = grip.opening()
    floor = tool_floor(lambda pts: surfaces(world, pts, top=TRAVEL_Z), (qx, qy), place_yaw, opening)
    ok, reason = carry(world, (px, py), pick_yaw, (qx, qy), place_yaw, floor=floor + FLOOR_CLEARANCE,
                        min_reach=tool_reach(opening), motion=CARRY_MOTION)
    if not ok:
        return let_go_and_rise(f"place: {reason}")
    if reason == "stopped":  # it touched its support: set it down on it before opening
        tip, yaw, _ = robot.tip_pose()
        target = max(float(tip[2]) - SET_DOWN, floor + FLOOR_CLEARANCE)
        if target < tip[2]:
            ok, reason = robot.move_tip((tip[0], tip[1], target), yaw, speed=SET_DOWN_SPEED, max_steps=MOVE_BUDGET)
            if not ok:
                return let_go_and_rise(f"set down: {reason}")
    grip.release()
    grip.move_fingers(grip.target_opening)
    ok, reason = robot.move_tip((qx, qy, TRAVEL_Z), place_yaw, max_steps=MOVE_BUDGET)
    if not ok:
        return False, f"retreat: {reason}"
    return True, "placed"


def _approach(world, xy, yaw: float, plan: dict) -> tuple[bool, str]:
    """Open the fingers while travelling to above the grasp, then go down around the object."""
    robot, grip = world.robot, world.effector
    grip.command(plan["opening"])
    start, start_yaw, _ = robot.path_start()
    above = max(plan["top"], plan["floor"]) + APPROACH_GAP
    reach = tool_reach(max(plan["opening"], grip.opening()))
    travel = travel_height(world, start[:2], xy, reach, hang=0.0, lowest=above)
    points, yaws, _ = column_path(start, start_yaw, xy, yaw, travel, above, above)
    ok, reason = robot.move_path(points[:-1], yaws[:-1], blend=BLEND, max_steps=2 * MOVE_BUDGET)
    if not ok:
        return False, reason
    if not grip.move_fingers(plan["opening"]):
        return False, "the fingers did not open"
    ok, reason = robot.move_tip((xy[0], xy[1], plan["tip_z"]), yaw, speed=CONTACT_SPEED,
                                max_steps=MOVE_BUDGET, until=grip.detect_contact)
    return ok, reason

