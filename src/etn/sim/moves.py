"""Arm moves and scene queries shared by the primitives (suction, gripper, drag, push).

The primitives (``etn.sim.primitives.pick_place``, ``etn.sim.grasp.grasp_place``,
``etn.sim.drag.pick_drag``, ``etn.sim.push.push``) are sequences of these moves:

* :func:`approach`: from where the tool is to a column, down until the cup touches something;
* :func:`carry`: lift what is held, carry it to another column turning it, lower it to contact;
* :func:`retreat` / :func:`retreat_height`: rise after a failure / after a release;
* :func:`hand_yaws`: the hand yaws of a pick and a place that turn the wrist least;
* scene queries: :func:`surfaces` (ray-tested heights under points), :func:`disc`,
  :func:`footprint`, :func:`travel_height`, :func:`column_top`, :func:`scene_boxes`,
  :func:`tool_bodies` (what never counts as an obstacle).

Units: metres, radians, world frame (z up, table at 0). Motion limits are those of
``etn.sim.robot``; every move has a step budget and returns ``(ok, reason)``; nothing raises.
The heights and margins below are the suction pick-and-place's; the other primitives take
them as they are or pass their own.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet

from etn.geometry import wrap_angle

#: Highest transfer and the retreat after a failure (m); the robot is then entirely
#: above the heightmap's near plane at 0.28 m.
TRAVEL_Z = 0.32
#: Rise (m) of the tool after a release. The robot is hidden from the heightmap camera,
#: so it need not go up to TRAVEL_Z to be out of view.
RETREAT = 0.05
#: Speed (m/s) of the final slow contact search.
CONTACT_SPEED = 0.1
#: The fast approach ends this far (m) above the highest surface found below (the rays
#: find it to float precision; the margin covers the held object settling in the grip).
APPROACH = 0.005
#: The slow contact search goes at most this far (m) below the table.
OVERSHOOT = 0.02
#: Clearance (m) of the held object (or the cup) over the bodies along a transfer.
CLEARANCE = 0.02
#: Corner radius (m) of the approach and carry motions.
BLEND = 0.02
#: Margin (m) added to the cup's or the held object's reach around the tool axis.
REACH_MARGIN = 0.005
#: Spacing (m) of the footprint points whose rays find the surface under an object.
FOOTPRINT_SPACING = 0.005
#: Footprint points are taken this far (m) inside the object's outline.
FOOTPRINT_INSET = 0.001
#: Margin (m) kept from the wrist joint's limits when choosing the hand yaws.
WRIST_MARGIN = 0.3
#: Step budget of one straight motion (at 480 Hz: 2.5 s of simulated time); the
#: approach and the carry, which each chain a travel, a descent and a contact search,
#: get twice as much.
MOVE_BUDGET = 1200


def retreat_height(robot, rise: float = RETREAT) -> float:
    """Where the tool rises to after a release: ``rise`` above where it let go (at most
    ``TRAVEL_Z``); the next approach flies from there at the height the scene needs."""
    return float(min(TRAVEL_Z, robot.tip_pose()[0][2] + rise))


def approach(world, xy, yaw: float) -> tuple[bool, str]:
    """From the current tool pose to the pick column at ``xy``, then down until the cup
    touches something; ok with reason "stopped" on contact."""
    robot, cup = world.robot, world.effector
    start, start_yaw, _ = robot.path_start()
    reach = cup.RADIUS + REACH_MARGIN
    surface = surfaces(world, disc(xy, cup.RADIUS), top=max(start[2], TRAVEL_Z)).max()
    low = surface + APPROACH
    travel = travel_height(world, start[:2], xy, reach, hang=0.0, lowest=low)
    points, yaws, speeds = column_path(start, start_yaw, xy, yaw, travel, low, bottom=-OVERSHOOT)
    ok, reason = robot.move_path(points, yaws, blend=BLEND, segment_speeds=speeds,
                                 max_steps=2 * MOVE_BUDGET, until=cup.detect_contact)
    if ok and reason != "stopped":
        return False, f"no contact down to tool height {-OVERSHOOT:.3f} m"
    return ok, reason


def carry(world, pick_xy, pick_yaw: float, place_xy, place_yaw: float, floor: float | None = None,
           min_reach: float = 0.0, motion: dict | None = None) -> tuple[bool, str]:
    """Lift the held object, carry it to the place column turning it on the way, and lower
    it until it touches something; ok with reason "stopped" on contact.

    A gripper (``etn.sim.grasp``) passes ``floor``, the lowest tool-tip height at the place
    (its fingers must stay above what lies under them; reaching it without contact is ok,
    reason "arrived", and the object is dropped from there), ``min_reach`` (m), the
    reach of its fingers around the tool axis, and ``motion``, limits for ``move_path``
    (e.g. ``{"accel": 6.0}``).

    The object turns wherever its whole sweep (a disc of its reach around the tool axis)
    is clear: during the transfer, and during the part of the lift and of the descent
    above the bounding boxes of the bodies around each column. The wrist turns at a
    steady share of the path, so the turn overlaps with the lift and the descent.
    """
    robot, cup = world.robot, world.effector
    p, held = world.p, cup.held_id
    start, start_yaw, q_start = robot.path_start()
    lo, _ = p.getAABB(held)
    tip, _, _ = robot.tip_pose()
    hang = max(0.0, float(tip[2] - lo[2]))  # how far the object hangs below the tip
    # The object's footprint relative to the tool axis, and where it lands at the place.
    foot = footprint(world, held) - np.asarray(tip[:2])
    reach = max(float(np.linalg.norm(foot, axis=1).max()) + REACH_MARGIN, min_reach)
    psi = robot.plan_yaws(start, start_yaw, q_start, [(place_xy[0], place_xy[1], start[2])], [place_yaw])
    turn = psi[-1] - psi[0]
    c, s = math.cos(turn), math.sin(turn)
    landing = foot @ np.array([[c, s], [-s, c]]) + np.asarray(place_xy)
    surface = surfaces(world, landing, top=TRAVEL_Z).max()
    low, bottom = surface + hang + APPROACH, hang - OVERSHOOT
    if floor is not None:
        low, bottom = max(low, floor + APPROACH), max(bottom, floor)
    travel = travel_height(world, pick_xy, place_xy, reach, hang=hang, lowest=low)
    # Heights above which the object may turn in each column.
    margin = hang + CLEARANCE + BLEND
    turn_pick = float(np.clip(column_top(world, pick_xy, reach) + margin, start[2], travel))
    turn_place = float(np.clip(max(column_top(world, place_xy, reach), surface) + margin, low, travel))
    # Share of the turn done by each turning stretch: up the pick column, across, down.
    lengths = np.array([travel - turn_pick, math.dist(pick_xy, place_xy), travel - turn_place])
    share = np.cumsum(lengths) / max(lengths.sum(), 1e-9)
    j7_start, j7_end = float(q_start[6]), wrap_angle(robot.wrist_angle(place_xy, place_yaw))

    def yaw_at(xy, fraction: float) -> float:  # hand yaw with j7 at that share of its turn
        return robot.wrist_angle(xy, 0.0) - (j7_start + fraction * (j7_end - j7_start))

    points, yaws, speeds = [], [], []

    def add(xy, z, yaw, speed=None):
        points.append((xy[0], xy[1], z))
        yaws.append(yaw)
        speeds.append(speed)

    add(pick_xy, turn_pick, start_yaw)  # lift clear of the neighbours without turning
    add(pick_xy, travel, yaw_at(pick_xy, share[0]))  # lift on, turning
    add(place_xy, travel, yaw_at(place_xy, share[1]))  # transfer, turning
    add(place_xy, turn_place, place_yaw)  # descend, finishing the turn
    add(place_xy, low, place_yaw)  # descend clear of the neighbours
    add(place_xy, bottom, place_yaw, CONTACT_SPEED)  # contact search
    # Contact is only looked for once the object is off its support: from the first
    # waypoint up the pick column on (repeated waypoints are dropped by the path).
    lifted = 1 if turn_pick > start[2] + 1e-6 else 2
    ok, reason = robot.move_path(points, yaws, blend=BLEND, segment_speeds=speeds,
                                 max_steps=2 * MOVE_BUDGET, until=cup.detect_contact,
                                 until_after=lifted, **(motion or {}))
    if ok and reason != "stopped" and (floor is None or bottom > floor):
        return False, f"no contact down to tool height {bottom:.3f} m"
    return ok, reason


def column_top(world, xy, reach: float) -> float:
    """Highest top (m) of the bounding boxes within ``reach`` of the vertical line at ``xy``
    (robot, cup, held object and ground excluded); 0 if there are none."""
    top = 0.0
    for lo, hi in scene_boxes(world):
        if (hi[2] > top and lo[0] - reach <= xy[0] <= hi[0] + reach
                and lo[1] - reach <= xy[1] <= hi[1] + reach):
            top = hi[2]
    return float(top)


def scene_boxes(world):
    """(lo, hi) bounding box of every body but the robot, cup, held object and ground."""
    p = world.p
    skip = tool_bodies(world) | {world.ground_id}
    for i in range(p.getNumBodies()):
        body = p.getBodyUniqueId(i)
        if body not in skip:
            yield p.getAABB(body)


def column_path(start, start_yaw: float, xy, yaw: float, travel: float, low: float, bottom: float):
    """Waypoints from ``start`` to the column at ``xy``: over at height ``travel`` (first
    rising to it in the start column if below it), turning to ``yaw`` on the way, down
    fast to ``low`` and at CONTACT_SPEED to ``bottom``. Returns (points, yaws, speeds)."""
    points, yaws, speeds = [], [], []
    if start[2] < travel - 1e-3:
        points.append((start[0], start[1], travel))
        yaws.append(start_yaw)
        speeds.append(None)
    if travel > low + 1e-3:
        points.append((xy[0], xy[1], travel))
        yaws.append(yaw)
        speeds.append(None)
    points.append((xy[0], xy[1], low))
    yaws.append(yaw)
    speeds.append(None)
    points.append((xy[0], xy[1], bottom))
    yaws.append(yaw)
    speeds.append(CONTACT_SPEED)
    return points, yaws, speeds


def retreat(robot) -> None:
    """Rise straight up to TRAVEL_Z (best effort, used after a failure)."""
    tip, yaw, _ = robot.tip_pose()
    robot.move_tip((tip[0], tip[1], max(TRAVEL_Z, tip[2])), yaw, max_steps=MOVE_BUDGET)



def hand_yaws(robot, pick_xy, pick_theta, place_xy, place_theta) -> tuple[float, float]:
    """Hand yaws for the pick and the place.

    Their difference is the commanded turn, taken modulo 2 pi so that the wrist joint
    j7 turns least between the two poses (the object ends the same either way); their
    common offset keeps j7 as near its current angle as the j7 limits (less
    WRIST_MARGIN) at both poses allow, so the approach barely turns the wrist.
    """
    # wrist_angle is linear in yaw: j7 = heading + pi/4 - yaw. With pick yaw y and turn t,
    # the place's j7 is the pick's j7 plus shift(t) = heading change - t.
    lo, hi = robot.lower[6] + WRIST_MARGIN, robot.upper[6] - WRIST_MARGIN
    base = wrap_angle(place_theta - pick_theta)
    best = None
    for turn in (base, base - 2 * math.pi, base + 2 * math.pi):
        shift = robot.wrist_angle(place_xy, turn) - robot.wrist_angle(pick_xy, 0.0)
        if max(lo, lo - shift) <= min(hi, hi - shift) and (best is None or abs(shift) < abs(best[1])):
            best = (turn, shift)
    if best is None:  # cannot happen for |turn| <= pi with these limits; centre the wrist
        turn, shift = base, robot.wrist_angle(place_xy, base) - robot.wrist_angle(pick_xy, 0.0)
        j7_pick = 0.5 * (lo + hi - shift)
    else:
        turn, shift = best
        j7_now = float(robot.joints()[6])
        j7_pick = float(np.clip(j7_now, max(lo, lo - shift), min(hi, hi - shift)))
    pick_yaw = wrap_angle(robot.wrist_angle(pick_xy, 0.0) - j7_pick)
    return pick_yaw, pick_yaw + turn


# ------------------------------------------------------------------ scene queries
def disc(xy, radius: float, spacing: float = FOOTPRINT_SPACING) -> np.ndarray:
    """Points (N, 2) covering a disc: its centre and rings out to ``radius``."""
    pts = [np.asarray(xy, dtype=np.float64)[None]]
    rings = max(1, int(math.ceil(radius / spacing)))
    for k in range(1, rings + 1):
        r = radius * k / rings
        n = max(6, int(math.ceil(2 * math.pi * r / spacing)))
        a = np.arange(n) * 2 * math.pi / n
        pts.append(np.asarray(xy) + r * np.stack([np.cos(a), np.sin(a)], axis=1))
    return np.concatenate(pts)


def footprint(world, body: int) -> np.ndarray:
    """World xy points (N, 2) covering the body's outline seen from above (its collision
    boxes, cylinders and spheres, FOOTPRINT_INSET inside; other shapes by their bounding box)."""
    p = world.p
    pos, orn = p.getBasePositionAndOrientation(body)
    base_rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    pts = []
    for shape in p.getCollisionShapeData(body, -1):
        kind, dims, local_pos, local_orn = shape[2], shape[3], shape[5], shape[6]
        rot = base_rot @ np.array(p.getMatrixFromQuaternion(local_orn)).reshape(3, 3)
        centre = np.asarray(pos) + base_rot @ np.asarray(local_pos)
        if kind == p.GEOM_BOX:
            hx, hy = (max(0.0, 0.5 * d - FOOTPRINT_INSET) for d in dims[:2])
            nx, ny = (max(2, int(math.ceil(2 * h / FOOTPRINT_SPACING)) + 1) for h in (hx, hy))
            gx, gy = np.meshgrid(np.linspace(-hx, hx, nx), np.linspace(-hy, hy, ny))
            local = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
        elif kind in (p.GEOM_CYLINDER, p.GEOM_SPHERE):
            radius = dims[1] if kind == p.GEOM_CYLINDER else dims[0]
            disc = disc((0.0, 0.0), max(0.0, radius - FOOTPRINT_INSET))
            local = np.c_[disc, np.zeros(len(disc))]
        else:
            lo, hi = p.getAABB(body)
            gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + FOOTPRINT_SPACING, FOOTPRINT_SPACING),
                                 np.arange(lo[1], hi[1] + FOOTPRINT_SPACING, FOOTPRINT_SPACING))
            return np.stack([np.minimum(gx.ravel(), hi[0]), np.minimum(gy.ravel(), hi[1])], axis=1)
        pts.append((local @ rot.T + centre)[:, :2])
    if not pts:
        lo, hi = p.getAABB(body)
        return np.array([[lo[0], lo[1]], [hi[0], hi[1]]])
    return np.concatenate(pts)


def tool_bodies(world) -> set:
    """Bodies that do not count as obstacles: the robot, its tool bodies and what it holds."""
    tool = world.effector
    return {world.robot.body, *tool.bodies(), getattr(tool, "held_id", None), world.robot.pedestal}


def surfaces(world, xy, top: float) -> np.ndarray:
    """Height (m) of the first surface below ``top`` at each point of ``xy`` (N, 2), by ray
    tests; 0 for the bare table. The robot, its cup and the held object are seen through:
    a ray that hits one of them is cast again from just below its bounding box, so the
    answer is what lies under them (for the held object: what it rests on)."""
    cid = world.p._client
    skip = tool_bodies(world)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    heights = np.zeros(len(xy))
    start = np.full(len(xy), float(top))
    pending = np.arange(len(xy))
    below: dict = {}
    for _ in range(4):
        if len(pending) == 0:
            break
        frm = np.c_[xy[pending], start[pending]].tolist()
        to = np.c_[xy[pending], np.full(len(pending), -0.01)].tolist()
        again = []
        for i, hit in zip(pending, pybullet.rayTestBatch(frm, to, physicsClientId=cid)):
            if hit[0] < 0:
                continue
            if hit[0] in skip:
                key = (hit[0], hit[1])
                if key not in below:
                    below[key] = pybullet.getAABB(hit[0], hit[1], physicsClientId=cid)[0][2] - 1e-4
                if below[key] > 0.0:
                    start[i] = min(start[i], below[key])
                    again.append(i)
                continue
            heights[i] = max(0.0, hit[3][2])
        pending = np.asarray(again, dtype=int)
    return heights


def travel_height(world, a_xy, b_xy, reach: float, hang: float, lowest: float) -> float:
    """Lowest tool-tip height (m) at which an object hanging ``hang`` m below the tip and
    reaching ``reach`` m around the tool axis clears, by CLEARANCE + BLEND, the bounding
    boxes of all bodies within ``reach`` of the segment a -> b; at least ``lowest``, at most
    TRAVEL_Z."""
    a, b = np.asarray(a_xy, dtype=np.float64), np.asarray(b_xy, dtype=np.float64)
    top = 0.0
    for lo, hi in scene_boxes(world):
        if hi[2] > top and segment_hits_box(a, b, np.asarray(lo[:2]) - reach, np.asarray(hi[:2]) + reach):
            top = hi[2]
    return float(min(TRAVEL_Z, max(lowest, top + hang + CLEARANCE + BLEND)))


def segment_hits_box(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """True if the 2-d segment a -> b meets the axis-aligned box [lo, hi] (slab test)."""
    t0, t1 = 0.0, 1.0
    d = b - a
    for k in range(2):
        if abs(d[k]) < 1e-12:
            if a[k] < lo[k] or a[k] > hi[k]:
                return False
            continue
        u, v = (lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]
        if u > v:
            u, v = v, u
        t0, t1 = max(t0, u), min(t1, v)
        if t0 > t1:
            return False
    return True
