"""A spatula for pushing: a flat vertical blade fixed under the Panda's hand.

The blade is its own body (a thin box with collision) held on the hand by a fixed
constraint, as the suction cup is (``etn.sim.effectors.Suction``), and reaches well
below the hand so that only the blade touches the scene. It has no activation:
``activate`` grasps nothing and ``release`` does nothing.

Frames: the blade's body frame is the hand's frame moved ``TOP_OFFSET + HEIGHT / 2``
along the tool axis (hand +z, pointing down). The blade is thin along the hand's x
axis and wide along its y axis, so a hand yaw ``theta`` makes the blade face world
direction ``theta`` (and ``theta + pi``: the blade is symmetric). Its bottom edge is
the tool tip, ``tool_length`` m from the hand origin.
"""

from __future__ import annotations

import pybullet

from etn.sim.effectors import CONTACT_DISTANCE, MountedTool
from etn.sim.objects import Box, make_body


class Spatula(MountedTool):
    """A push blade, ``WIDTH`` wide, ``THICKNESS`` thick and ``HEIGHT`` tall (m).

    Attributes:
        blade: body id of the blade.
        mount: id of the constraint holding it on the hand.
    """

    WIDTH = 0.05
    THICKNESS = 0.005
    HEIGHT = 0.1
    #: Blade top below the hand origin (inside the hand's housing, as the suction cup's).
    TOP_OFFSET = 0.07
    tool_length = TOP_OFFSET + HEIGHT
    #: Force limit (N) of the blade-to-hand constraint (pushing 1 g cubes needs far less).
    MAX_FORCE = 100.0
    MASS = 0.05
    #: Friction of the blade (low, so that cubes slide along it rather than roll over it).
    FRICTION = 0.3
    #: Constraint-solver iterations of a world with the spatula (PyBullet's default is 50;
    #: the world applies it, ``etn.sim.world.World.apply_physics``).
    #: The spatula pushes piles of many small cubes, whose contacts make up most of a
    #: step's cost; 10 iterations keep heaps of 1 g cubes stable at a fifth of it.
    SOLVER_ITERATIONS = 10

    def __init__(self, world, robot):
        super().__init__(world, robot)
        half = (self.THICKNESS / 2, self.WIDTH / 2, self.HEIGHT / 2)
        self.blade = make_body(world, [Box(half)], (0, 0, 1.0), mass=self.MASS,
                               color=(0.75, 0.75, 0.8, 1.0), kind="fixed", friction=self.FRICTION)
        self.mount_tool(self.blade, self.TOP_OFFSET + 0.5 * self.HEIGHT, self.MAX_FORCE)

    def contacts(self) -> list[int]:
        """Ids of the bodies the blade touches (the robot excluded), one per contact point."""
        robot = self.robot.body
        return [c[2] for c in pybullet.getContactPoints(bodyA=self.blade, physicsClientId=self._cid)
                if c[8] < CONTACT_DISTANCE and c[2] != robot]

    def detect_contact(self) -> bool:
        """True if the blade touches anything but the robot."""
        return bool(self.contacts())
