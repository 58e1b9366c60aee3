"""End effectors mounted on the Panda's hand.

:class:`Suction` lives here; other effectors subclass :class:`Effector`, set
``tool_length`` on the robot the same way, and are registered by name in
``etn.sim.world.EFFECTORS``.

Frames: the hand link's +z axis is the tool axis (pointing down in top-down
poses); the tool tip lies ``tool_length`` m along it from the hand origin.
"""

from __future__ import annotations

import pybullet

from etn.sim.objects import Cylinder, make_body
from etn.sim.robot import HAND_LINK

#: Two bodies touch when their contact distance is below this (m).
CONTACT_DISTANCE = 1e-3


class Effector:
    """Common interface of end effectors.

    Subclasses create their bodies in ``__init__``, set ``robot.tool_length``
    and implement the methods below.
    """

    #: m from the hand origin to the tool tip.
    tool_length = 0.0

    def __init__(self, world, robot):
        self.world = world
        self.robot = robot
        self.p = world.p
        self._cid = world.p._client  # for direct pybullet calls in hot loops
        robot.tool_length = self.tool_length

    def detect_contact(self) -> bool:
        """True if the tool (or what it holds) touches something."""
        raise NotImplementedError

    def activate(self) -> bool:
        """Switch the tool on (e.g. suction); returns True if something was grasped."""
        return False

    def release(self) -> None:
        """Switch the tool off, letting go of anything held."""

    def check_grasp(self) -> bool:
        """True if the tool holds an object."""
        return False

    def snap(self) -> None:
        """Re-seat the tool bodies on the hand after the arm was teleported."""

    def bodies(self) -> list[int]:
        """Body ids of the tool (kept across world resets, hidden from the camera)."""
        return []

    def constraints(self) -> list[int]:
        """Constraint ids that hold the tool together or on the hand (kept across resets)."""
        return []


class MountedTool(Effector):
    """An effector made of one rigid body fixed to the hand by a compliant constraint
    (Ravens' way: the tool gives a little when pressed instead of pushing objects through
    the table). Subclasses build the body and call :meth:`mount_tool`."""

    def mount_tool(self, body: int, centre_below_hand: float, max_force: float) -> None:
        """Fix ``body`` on the tool axis with its centre ``centre_below_hand`` m below the
        hand origin, by a fixed constraint of force limit ``max_force`` (N); the body is
        part of the robot (not a scene object, hidden from the camera, no arm collisions)."""
        p, robot, world = self.p, self.robot, self.world
        self.tool_body = body
        world.forget_body(body)
        world.camera_hidden_ids.append(body)
        # The tool overlaps the hand's housing: never collide with the arm.
        for link in range(-1, p.getNumJoints(robot.body)):
            p.setCollisionFilterPair(body, robot.body, -1, link, 0)
        self._offset = [0.0, 0.0, centre_below_hand]
        # Constraint frames are relative to the link's centre of mass, not its URDF frame.
        state = p.getLinkState(robot.body, HAND_LINK)
        com_pos, com_orn = p.invertTransform(state[2], state[3])
        mount_pos, mount_orn = p.multiplyTransforms(com_pos, com_orn, self._offset, [0, 0, 0, 1])
        self.mount = p.createConstraint(
            robot.body, HAND_LINK, body, -1, p.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=mount_pos, childFramePosition=[0, 0, 0],
            parentFrameOrientation=mount_orn)
        p.changeConstraint(self.mount, maxForce=max_force)
        self.snap()

    def bodies(self) -> list[int]:
        return [self.tool_body]

    def constraints(self) -> list[int]:
        return [self.mount]

    def snap(self) -> None:
        """Teleport the tool to its mounted pose on the hand (after the arm was teleported)."""
        p = self.p
        state = p.getLinkState(self.robot.body, HAND_LINK, computeForwardKinematics=True)
        pos, orn = p.multiplyTransforms(state[4], state[5], self._offset, [0, 0, 0, 1])
        p.resetBasePositionAndOrientation(self.tool_body, pos, orn)
        p.resetBaseVelocity(self.tool_body, [0, 0, 0], [0, 0, 0])


class Suction(MountedTool):
    """A suction cup: a cylinder (with collision) fixed to the Panda hand by a compliant constraint.

    As in Ravens, the cup is its own body held by a fixed constraint of limited
    force (``MAX_FORCE``), so it gives a little when pressed instead of pushing
    objects through the table, and it reaches below the (disabled) fingers so it
    touches objects first. Suction sticks to whatever rigid body the cup touches,
    keeping the current relative pose; fixed bodies cannot be picked.

    Attributes:
        cup: body id of the cup.
        held_id: body id of the held object, or None.
    """

    RADIUS = 0.012
    LENGTH = 0.09
    #: Cup top below the hand origin (inside the hand's housing, which ends at
    #: 0.083 m; the disabled fingertips reach 0.145 m), m.
    TOP_OFFSET = 0.07
    tool_length = TOP_OFFSET + LENGTH
    #: Force limit (N) of the cup-to-hand and cup-to-object constraints.
    MAX_FORCE = 50.0

    def __init__(self, world, robot):
        super().__init__(world, robot)
        p = self.p
        self.cup = make_body(world, [Cylinder(self.RADIUS, self.LENGTH)], (0, 0, 1.0), mass=0.05,
                             color=(0.9, 0.9, 0.9, 1.0), kind="fixed")
        # Cup centre on the tool axis, half its length above the tip.
        self.mount_tool(self.cup, self.TOP_OFFSET + 0.5 * self.LENGTH, self.MAX_FORCE)
        self.held_id: int | None = None
        self._grip: int | None = None

    def _contacts(self, body: int, exclude=()) -> list:
        """Contact points of ``body`` (as bodyA) that actually touch (PyBullet also lists
        points up to a few mm apart), excluding bodies in ``exclude``."""
        return [c for c in pybullet.getContactPoints(bodyA=body, physicsClientId=self._cid)
                if c[2] not in exclude and c[8] < CONTACT_DISTANCE]

    def detect_contact(self) -> bool:
        """True if the cup touches anything or, while holding, the held object touches anything else."""
        robot = self.robot.body
        if self.held_id is not None:
            cup = self.cup
            for c in pybullet.getContactPoints(bodyA=self.held_id, physicsClientId=self._cid):
                if c[8] < CONTACT_DISTANCE and c[2] != cup and c[2] != robot:
                    return True
            return False
        for c in pybullet.getContactPoints(bodyA=self.cup, physicsClientId=self._cid):
            if c[8] < CONTACT_DISTANCE and c[2] != robot:
                return True
        return False

    def activate(self) -> bool:
        """Stick to the rigid body the cup touches; returns True if one was grasped."""
        if self.held_id is not None:
            return True
        touched = [c[2] for c in self._contacts(self.cup, exclude=(self.robot.body,))]
        rigid = [b for b in touched if self.world.kind(b) == "rigid"]
        if not rigid:
            return False  # nothing, the table, or only fixed bodies under the cup
        body = max(set(rigid), key=rigid.count)  # the body with the most contact points
        p = self.p
        cup_pos, cup_orn = p.getBasePositionAndOrientation(self.cup)
        obj_pos, obj_orn = p.getBasePositionAndOrientation(body)
        inv_pos, inv_orn = p.invertTransform(cup_pos, cup_orn)
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, obj_pos, obj_orn)
        self._grip = p.createConstraint(
            self.cup, -1, body, -1, p.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=rel_pos, childFramePosition=[0, 0, 0],
            parentFrameOrientation=rel_orn, childFrameOrientation=[0, 0, 0, 1])
        p.changeConstraint(self._grip, maxForce=self.MAX_FORCE)
        self.held_id = body
        return True

    def release(self) -> None:
        """Let go of the held object, if any."""
        if self._grip is not None:
            self.p.removeConstraint(self._grip)
        self._grip = None
        self.held_id = None

    def check_grasp(self) -> bool:
        return self.held_id is not None


