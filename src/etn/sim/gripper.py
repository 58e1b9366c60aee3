"""The parallel-jaw gripper: the Panda hand's own two fingers.

The Panda body from pybullet_data already has the fingers (links 9 and 10, prismatic
joints along the hand's +y and -y, 0..0.05 m each at ``globalScaling`` 1.25). PyBullet
ignores the URDF's mimic joint, so a gear constraint (``JOINT_GEAR``, gear ratio -1)
ties the two joints together: both fingers always stand at the same opening, and a
finger that meets an object first cannot push it off centre by itself. Both finger
motors get the same POSITION_CONTROL target with a force limit: closing on an object
squeezes it with ``GRIP_FORCE`` per finger.

Frames (hand frame, see ``etn.sim.robot``): the tool axis is +z; the fingers close
along the hand's y axis, i.e. the world direction ``yaw + pi/2`` for a hand yaw ``yaw``;
the tool tip is the middle of the fingertips, ``TIP`` m along the tool axis. A joint
opening ``q`` puts each finger's inner face (at the tip) ``q + PAD_OFFSET`` m from the axis.

Holding. The object is held by friction alone (finger friction ``FINGER_FRICTION``,
stiffened finger contacts): tests/sim/test_gripper.py checks that a held box keeps its
pose relative to the hand within 2 mm over a whole place motion. :meth:`check_grasp`
is true when both fingers touch the same rigid body and are not fully closed.
"""

from __future__ import annotations

import pybullet

from etn.sim.effectors import CONTACT_DISTANCE, Effector
from etn.sim.robot import FINGER_LINKS, HAND_LINK

#: Fingertips below the hand origin along the tool axis (m) (the pads' lowest points).
TIP = 0.1415
#: Inner face of a finger at the tip, relative to its joint opening (m): the convex
#: collision hull of the pad reaches 1 mm past the joint's zero.
PAD_OFFSET = -0.001
#: Joint range of each finger (m), at the robot's scale.
MAX_OPENING = 0.05
#: Finger geometry near the tip, for clearance checks (m): half-width along the hand's
#: x axis, and thickness (inner face to outer face, along y) of the lowest 2 cm.
FINGER_HALF_WIDTH = 0.0135
FINGER_THICKNESS = 0.025
#: The hand's housing (the palm): its underside lies PALM_HEIGHT above the fingertips; its
#: footprint's half extents along the hand's x and y axes (m).
PALM_HEIGHT = 0.058
PALM_HALF = (0.03, 0.13)


class ParallelGripper(Effector):
    """The Panda's two fingers, geared together, as a parallel-jaw gripper.

    Attributes:
        held_id: body id of the held object (set by a verified :meth:`activate`), or None.
        gear: the gear constraint between the fingers.
    """

    tool_length = TIP
    #: Squeezing force of each finger motor (N), and finger speed (m/s): the URDF's
    #: effort and velocity limits.
    GRIP_FORCE = 20.0
    FINGER_SPEED = 0.2
    #: Force limit of the gear constraint (N): enough to keep the fingers symmetric.
    GEAR_FORCE = 20.0
    #: Opening (m, each finger) the fingers start at, and below which a grasp counts as
    #: fully closed (nothing between the fingers).
    REST_OPENING = 0.0
    MIN_HELD_OPENING = 0.001
    #: Finger contact: friction, and stiffness (N/m) / damping of the contacts (the URDF's
    #: 30000 / 1000 lets a squeezed object sink ~1 mm into the pads and creep).
    FINGER_FRICTION = 1.0
    FINGER_SPINNING_FRICTION = 0.1
    CONTACT_STIFFNESS = 1e5
    CONTACT_DAMPING = 1e3
    #: Simulation steps allowed for the fingers to close on an object or to open.
    CLOSE_STEPS = 360
    #: The fingers have stopped when their opening changes less than this per step (m).
    STALL = 2e-6

    def __init__(self, world, robot):
        super().__init__(world, robot)
        p = self.p
        body = robot.body
        self.fingers = tuple(FINGER_LINKS)
        for link in self.fingers:
            # The robot takes the fingers out of collisions (for the suction): put them back.
            p.setCollisionFilterGroupMask(body, link, 1, 0xFFFF)
            p.changeDynamics(body, link, lateralFriction=self.FINGER_FRICTION,
                             spinningFriction=self.FINGER_SPINNING_FRICTION,
                             contactStiffness=self.CONTACT_STIFFNESS, contactDamping=self.CONTACT_DAMPING)
        # PyBullet ignores the URDF mimic joint: gear the fingers together (q10 = q9).
        self.gear = p.createConstraint(body, self.fingers[0], body, self.fingers[1], p.JOINT_GEAR,
                                       [1, 0, 0], [0, 0, 0], [0, 0, 0])
        p.changeConstraint(self.gear, gearRatio=-1, erp=0.1, maxForce=self.GEAR_FORCE)
        self.held_id: int | None = None
        self.target_opening = self.REST_OPENING
        self.snap()

    # ------------------------------------------------------------ interface
    def bodies(self) -> list[int]:
        return []  # the fingers are links of the robot body

    def constraints(self) -> list[int]:
        return [self.gear]

    def snap(self) -> None:
        """Fingers to the rest opening, at rest, after the arm was teleported (or a reset)."""
        body = self.robot.body
        for link in self.fingers:
            pybullet.resetJointState(body, link, self.REST_OPENING, 0.0, physicsClientId=self._cid)
        self.command(self.REST_OPENING)

    def command(self, opening: float, force: float | None = None) -> None:
        """Drive both fingers towards ``opening`` (m each, clipped to the joint range)."""
        opening = min(max(float(opening), 0.0), MAX_OPENING)
        self.target_opening = opening
        force = self.GRIP_FORCE if force is None else float(force)
        for link in self.fingers:
            pybullet.setJointMotorControl2(self.robot.body, link, pybullet.POSITION_CONTROL,
                                           targetPosition=opening, force=force,
                                           maxVelocity=self.FINGER_SPEED, physicsClientId=self._cid)

    def opening(self) -> float:
        """Current opening (m): the mean of the two finger joints."""
        body = self.robot.body
        return 0.5 * sum(pybullet.getJointState(body, link, physicsClientId=self._cid)[0]
                         for link in self.fingers)

    def finger_joints(self) -> tuple[float, float]:
        body = self.robot.body
        return tuple(pybullet.getJointState(body, link, physicsClientId=self._cid)[0] for link in self.fingers)

    def move_fingers(self, opening: float, max_steps: int | None = None) -> bool:
        """Command ``opening`` and step until the fingers get there or stall (on an
        object); False if they are still moving after the budget."""
        self.command(opening)
        last = self.opening()
        still = 0
        for _ in range(self.CLOSE_STEPS if max_steps is None else int(max_steps)):
            self.world.step()
            now = self.opening()
            if abs(now - self.target_opening) < 2e-4:
                return True
            still = still + 1 if abs(now - last) < self.STALL else 0
            if still >= 5:
                return True
            last = now
        return False

    # ------------------------------------------------------------ contacts
    def _finger_contacts(self, link: int) -> list:
        return [c for c in pybullet.getContactPoints(bodyA=self.robot.body, linkIndexA=link,
                                                     physicsClientId=self._cid)
                if c[8] < CONTACT_DISTANCE and c[2] != self.robot.body]

    def detect_contact(self) -> bool:
        """True if a finger or the palm touches anything but the held object or, while
        holding, the held object touches anything but the robot."""
        robot = self.robot.body
        held = self.held_id
        for link in (*self.fingers, HAND_LINK):
            for c in self._finger_contacts(link):
                if c[2] != held:
                    return True
        if held is not None:
            for c in pybullet.getContactPoints(bodyA=held, physicsClientId=self._cid):
                if c[8] < CONTACT_DISTANCE and c[2] != robot:
                    return True
        return False

    def gripped_body(self) -> int | None:
        """The rigid body both fingers touch while not fully closed, else None."""
        if self.opening() < self.MIN_HELD_OPENING:
            return None
        touched = [{c[2] for c in self._finger_contacts(link)} for link in self.fingers]
        common = [b for b in touched[0] & touched[1] if self.world.kind(b) == "rigid"]
        return min(common) if common else None

    # ------------------------------------------------------------ grasping
    def activate(self) -> bool:
        """Close the fingers (stepping the simulation until they stall) and check the grasp;
        returns True if a rigid body is held between them."""
        if self.held_id is not None:
            return True
        self.move_fingers(0.0)
        self.held_id = self.gripped_body()
        return self.held_id is not None

    def check_grasp(self) -> bool:
        """True if an object grasped by :meth:`activate` is still between both fingers."""
        if self.held_id is None:
            return False
        return self.gripped_body() == self.held_id

    def release(self, opening: float | None = None) -> None:
        """Let go: command the fingers open (to ``opening``, default 1 cm wider than now).
        Does not step the simulation; the caller waits (e.g. :meth:`move_fingers`)."""
        self.held_id = None
        self.command(self.opening() + 0.01 if opening is None else opening)
