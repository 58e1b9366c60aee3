"""A low pick-and-place for linked bodies (the rope's beads): Ravens' PickPlace with height 0.02.

``pick_drag(world, pick=(x, y, theta), place=(x, y, theta)) -> (ok, reason)``, like
``etn.sim.primitives.pick_place``, except that the grasped body is lifted only
``LIFT`` above where it was grasped and dragged at that height, slowly and without
contact checks (the rest of the rope trails over the table, touching the held bead),
to the place column. There it is lowered at ``CONTACT_SPEED`` until it touches
something it is not linked to by a constraint (the table, a bead farther along),
released, and the tool rises to ``TRAVEL_Z``.
"""

from __future__ import annotations

import math

import numpy as np

from etn.geometry import wrap_angle as _wrap

#: Tool-tip height (m) of the moves to the pick and of the final retreat.
TRAVEL_Z = 0.32
#: Height (m) of the drag above the grasp, and its speed (m/s).
LIFT, DRAG_SPEED = 0.02, 0.15
#: Speed (m/s) of the contact searches; they go at most this far below the table (m).
CONTACT_SPEED, OVERSHOOT = 0.1, 0.02
#: The fast part of the approach ends this far above the highest surface below (m).
APPROACH = 0.01
#: Step budget of one motion.
MOVE_BUDGET = 4000


def pick_drag(world, pick, place) -> tuple[bool, str]:
    """Pick at ``pick``, drag low to ``place`` and put down there; see the module docstring."""
    robot, cup = world.robot, world.effector
    if robot is None or cup is None:
        return False, "this world has no robot"
    (px, py, ptheta), (qx, qy, qtheta) = ([float(v) for v in a] for a in (pick, place))
    # Hand yaws: the turn is place - pick; their common offset centres the wrist (j7).
    turn = _wrap(qtheta - ptheta)
    pick_yaw = _wrap(0.5 * (robot.wrist_angle((px, py), 0.0) + robot.wrist_angle((qx, qy), turn)))
    place_yaw = pick_yaw + turn

    def fail(reason: str) -> tuple[bool, str]:
        cup.release()
        tip, yaw, _ = robot.tip_pose()
        robot.move_tip((tip[0], tip[1], max(TRAVEL_Z, tip[2])), yaw, max_steps=MOVE_BUDGET)
        return False, reason

    top = _surface(world, (px, py), cup.RADIUS)
    for target, speed, until in (((px, py, TRAVEL_Z), None, None), ((px, py, top + APPROACH), None, None),
                                 ((px, py, -OVERSHOOT), CONTACT_SPEED, cup.detect_contact)):
        ok, reason = _move(robot, target, pick_yaw, speed, until)
        if not ok:
            return fail(f"pick: {reason}")
    if reason != "stopped":
        return fail(f"pick: no contact down to tool height {-OVERSHOOT:.3f} m")
    cup.activate()
    if not cup.check_grasp():
        cup.release()
        ok, reason = _move(robot, (px, py, TRAVEL_Z), pick_yaw)
        return (True, "nothing grasped") if ok else (False, f"lift: {reason}")
    held, grasp_z = cup.held_id, float(robot.tip_pose()[0][2])
    linked = _linked(world, held)

    def touches() -> bool:  # the held body touches something it is not linked to
        for c in world.p.getContactPoints(bodyA=held):
            if c[8] < 1e-3 and c[2] not in linked:
                return True
        return False

    drag_z = grasp_z + LIFT
    for target, speed, until in (((px, py, drag_z), DRAG_SPEED, None), ((qx, qy, drag_z), DRAG_SPEED, None),
                                 ((qx, qy, grasp_z - LIFT - OVERSHOOT), CONTACT_SPEED, touches)):
        ok, reason = _move(robot, target, place_yaw, speed, until)
        if not ok:
            return fail(f"place: {reason}")
    cup.release()
    ok, reason = _move(robot, (qx, qy, TRAVEL_Z), place_yaw)
    return (True, "placed") if ok else (False, f"retreat: {reason}")


def _move(robot, target, yaw, speed=None, until=None) -> tuple[bool, str]:
    kwargs = {} if speed is None else {"speed": speed}
    return robot.move_tip(target, yaw, max_steps=MOVE_BUDGET, until=until, **kwargs)


def _linked(world, body: int) -> set:
    """``body``, the bodies joined to it by a constraint, and the robot's bodies."""
    p = world.p
    out = {body, world.robot.body, world.effector.cup}
    for i in range(p.getNumConstraints()):
        info = p.getConstraintInfo(p.getConstraintUniqueId(i))
        if body in (info[0], info[2]):
            out.update((info[0], info[2]))
    return out


def _surface(world, xy, radius: float) -> float:
    """Highest surface (m) under a disc of ``radius`` at ``xy`` (robot skipped); 0 for the table."""
    p = world.p
    offsets = [(0.0, 0.0)] + [(radius * math.cos(a), radius * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 8,
                                                                                               endpoint=False)]
    starts = [[xy[0] + dx, xy[1] + dy, TRAVEL_Z] for dx, dy in offsets]
    ends = [[xy[0] + dx, xy[1] + dy, -0.01] for dx, dy in offsets]
    skip = {world.robot.body, world.effector.cup}
    hits = [h[3][2] for h in p.rayTestBatch(starts, ends) if h[0] >= 0 and h[0] not in skip]
    return max([0.0] + hits)

