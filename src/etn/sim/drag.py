"""A low pick-and-place for linked bodies (the rope's beads): Ravens' PickPlace with height 0.02.

``pick_drag(world, pick=(x, y, theta), place=(x, y, theta)) -> (ok, reason)``, like
``etn.sim.primitives.pick_place``:

1. Approach and grasp as the suction primitive does (``etn.sim.moves.approach``: over at
   the lowest height clear of the scene, down until the cup touches a bead).
2. One motion, its corners rounded by ``BLEND`` arcs: lift the bead only ``LIFT``
   above where it was grasped, drag it at that height at ``DRAG_SPEED`` to the place
   column (the rest of the rope trails over the table, pulled along by its links), and
   lower it at ``CONTACT_SPEED`` until something holds it up -- the table or another
   bead under it (a contact whose normal is within ``SUPPORT_NORMAL_Z`` of vertical;
   its neighbours touch it from the sides all the time, so "any contact" would not do).
3. Release and rise ``RETREAT`` above the place. The arm is hidden from the heightmap
   camera, and nothing in a rope scene stands higher than a few beads, so the tool
   does not go up to ``moves.TRAVEL_Z``; the next approach starts from there.
"""

from __future__ import annotations

from etn.geometry import wrap_angle as _wrap
from etn.sim import moves

#: Height (m) of the drag above the grasp, and its speed (m/s); faster drags were seen to
#: fling the rope's tail (29 of 30 test seeds solved at 0.35 m/s, 30 of 30 at 0.25).
LIFT, DRAG_SPEED = 0.02, 0.25
#: A contact holds the held bead up when its normal is this close to vertical (cos).
SUPPORT_NORMAL_Z = 0.7
#: Speed (m/s) of the final descent; it goes at most this far below the grasp height (m).
CONTACT_SPEED, OVERSHOOT = 0.2, 0.02
#: Corner radius (m) of the lift-drag-lower motion (within the lift).
BLEND = 0.005
#: Rise (m) of the tool after the release.
RETREAT = 0.03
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
        moves.retreat(robot)
        return False, reason

    def rise(xy, yaw) -> tuple[bool, str]:
        height = moves.retreat_height(robot, RETREAT)
        return robot.move_tip((xy[0], xy[1], height), yaw, max_steps=MOVE_BUDGET)

    ok, reason = moves.approach(world, (px, py), pick_yaw)
    if not ok:
        return fail(f"pick: {reason}")
    cup.activate()
    if not cup.check_grasp():
        cup.release()
        ok, reason = rise((px, py), pick_yaw)
        return (True, "nothing grasped") if ok else (False, f"lift: {reason}")
    held, grasp_z = cup.held_id, float(robot.tip_pose()[0][2])
    tool = {robot.body, *cup.bodies()}

    def supported() -> bool:  # something holds the held bead up: the table, another bead
        for c in world.p.getContactPoints(bodyA=held):
            # c[7] is the contact normal on B, pointing to the held bead: up when B is below.
            if c[8] < 1e-3 and c[2] not in tool and c[7][2] > SUPPORT_NORMAL_Z:
                return True
        return False

    drag_z = grasp_z + LIFT
    points = [(px, py, drag_z), (qx, qy, drag_z), (qx, qy, grasp_z - LIFT - OVERSHOOT)]
    # The bead rests on the table until lifted: look for support only after the drag.
    ok, reason = robot.move_path(points, [pick_yaw, place_yaw, place_yaw], blend=BLEND,
                                 segment_speeds=[DRAG_SPEED, DRAG_SPEED, CONTACT_SPEED],
                                 max_steps=MOVE_BUDGET, until=supported, until_after=2)
    if not ok:
        return fail(f"place: {reason}")
    cup.release()
    ok, reason = rise((qx, qy), place_yaw)
    return (True, "placed") if ok else (False, f"retreat: {reason}")
