"""Motion primitives: the Ravens pick-and-place with a suction cup.

``pick_place(world, pick=(x, y, theta), place=(x, y, theta)) -> (ok, reason)``
(also ``World.pick_place``). Positions are world metres, angles radians.
Heights are not part of the action: both descents stop on contact, as in
Ravens, where the z of the poses only sets where the descents start.

Sequence
--------
1. Approach: from where the tool is (above the last place, or home) to above the
   pick with the pick's tool yaw, then down until the cup touches something:
   fast to ``APPROACH`` m above the highest surface a ray test finds under the
   cup, then at ``CONTACT_SPEED`` (a contact search).
2. Suction on. If nothing was grasped (empty table, a fixed body), release and
   rise to ``TRAVEL_Z``: ``(True, "nothing grasped")``.
3. Carry: lift, transfer and descend at the place with the place's tool yaw, so
   the object turns by ``place.theta - pick.theta``, until the *held object*
   touches something (fast to ``APPROACH`` above the highest surface under the
   object's footprint at the place, found by rays at the footprint's points,
   then slowly, down to the table if need be: into a fixture, for instance).
4. Release and rise straight up by ``RETREAT`` (5 cm). The heightmap camera does not
   see the robot (``etn.sim.camera`` hides it), so the arm waits there, low, instead
   of climbing to ``TRAVEL_Z`` and back down for the next pick (a fifth fewer
   simulation steps per pick-and-place); failed motions still rise to ``TRAVEL_Z``.

Heights of the moves: the tool travels only as high as the scene needs. The
transfer of step 3 (and the approach of step 1) runs at the lowest height that
keeps the held object (or the cup) ``CLEARANCE`` above every body whose bounding
box comes within the object's reach of the straight line between the two
columns (bounding boxes are conservative; the robot, its cup and the held object
itself do not count), and never above ``TRAVEL_Z``. The turn happens only at that
height, where the object's whole sweep is clear; the lift and the descent are
vertical. Each of steps 1 and 3 is one motion whose corners are rounded by arcs
of radius ``BLEND`` (the clearance includes it), so the arm sweeps through them
instead of stopping; motion limits are those of ``etn.sim.robot``.

Yaw: the cup is round, so only the yaw *change* matters. The pick's hand yaw is
chosen to keep the wrist joint (j7) where it is, as far as the two poses' j7
limits allow, so the approach barely turns the wrist and the whole turn happens
during the transfer.

Reachability of the pick and place (at table and travel height) is checked
before moving. Every motion has a step budget; running out of it, or an
unreachable pose, returns ``(False, reason)`` after releasing and rising. Nothing raises, nothing
hangs. On success the reason says what happened ("placed", "nothing grasped").

The moves and the constants named here (``TRAVEL_Z``, ``APPROACH``, ...) are
``etn.sim.moves``'s, shared with the other primitives.
"""

from __future__ import annotations

from etn.sim.moves import MOVE_BUDGET, TRAVEL_Z, approach, carry, hand_yaws, retreat, retreat_height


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
    pick_yaw, place_yaw = hand_yaws(robot, (px, py), ptheta, (qx, qy), qtheta)
    # Check both columns (table to travel height) before moving, so that an
    # unreachable place never leaves an object dropped mid-air.
    for name, (x, y, yaw) in (("pick", (px, py, pick_yaw)), ("place", (qx, qy, place_yaw))):
        for z in (0.0, TRAVEL_Z):
            if not robot.reachable((x, y, z), yaw):
                return False, f"{name} ({x:.3f}, {y:.3f}) at tool height {z:.2f} m is out of reach"

    def fail(reason: str) -> tuple[bool, str]:
        cup.release()
        retreat(robot)
        return False, reason

    ok, reason = approach(world, (px, py), pick_yaw)
    if not ok:
        return fail(f"pick: {reason}")
    cup.activate()
    if not cup.check_grasp():
        cup.release()
        ok, reason = robot.move_tip((px, py, TRAVEL_Z), pick_yaw, max_steps=MOVE_BUDGET)
        if not ok:
            return False, f"lift: {reason}"
        return True, "nothing grasped"
    ok, reason = carry(world, (px, py), pick_yaw, (qx, qy), place_yaw)
    if not ok:
        return fail(f"place: {reason}")
    cup.release()
    ok, reason = robot.move_tip((qx, qy, retreat_height(robot)), place_yaw, max_steps=MOVE_BUDGET)
    if not ok:
        return False, f"retreat: {reason}"
    return True, "placed"


def _pose(action) -> tuple[float, float, float]:
    x, y, theta = (float(v) for v in action)
    return x, y, theta
