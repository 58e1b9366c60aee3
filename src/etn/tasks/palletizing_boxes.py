"""palletizing-boxes: stack 18 boxes, arriving one at a time, on a pallet (zone metric).

The pallet (Ravens': 0.30 x 0.25 x 0.0375 m) is fixed at (0.5, 0.25). The boxes (about
9 x 5.7 x 5.7 cm, cardboard shades) make a 0.19 m cube of 3 layers of 2 x 3, each layer
turned by 90 degrees. They wait out of
sight; one is dropped at (0.5, -0.25, 0.1) with a random yaw whenever no box is in
the spawn half (y in [-0.5, 0]) of the workspace. Zone metric: the share of the
boxes' points over the pallet's 0.3 x 0.25 zone (boxes not yet spawned count as
outside). Once all 18 have spawned, the episode ends after the next action.
"""

from __future__ import annotations

import math

import numpy as np

from etn.sim import shapes
from etn.sim.objects import Box, make_body
from etn.tasks.base import Goal, Task, planar_pose

PALLET_POSE = np.array([0.5, 0.25, 0.0])
#: The pallet (``pallet/pallet.urdf``, its mesh scaled by 0.25): extent (m), and the heights
#: (m) of its bottom and top; it collides as one solid block (PyBullet's convex hull of the
#: mesh), while its top boards, stringers and bottom boards are drawn.
PALLET_SIZE, PALLET_BOTTOM, PALLET_TOP = (0.3, 0.25), 0.00125, 0.03875
#: Drawn structure: the x spans (m) of the 7 top deck boards (5 mm thick, along y), of the
#: bottom boards (the top ones but the second and sixth), and the y of the three 1 cm
#: stringers along x between the decks.
TOP_BOARDS = ((-0.15, -0.115), (-0.0975, -0.0725), (-0.055, -0.03), (-0.0125, 0.0125), (0.03, 0.055),
              (0.0725, 0.0975), (0.115, 0.15))
BOTTOM_BOARDS = TOP_BOARDS[:1] + TOP_BOARDS[2:5] + TOP_BOARDS[6:]
STRINGERS_Y, BOARD, STRINGER = (-0.12, 0.0, 0.12), 0.005, 0.01
ZONE_SIZE = (0.3, 0.25)
#: The stack: edge of the cube, gap between boxes (m), boxes per (x, y, z).
STACK, GAP, STACK_DIM = 0.19, 0.01, (2, 3, 3)
#: One box: the long side (x) and the two short ones (m).
BOX_SIZE = ((STACK - GAP) / 2, (STACK - 2 * GAP) / 3, (STACK - 2 * GAP) / 3)
SPAWN_XYZ = (0.5, -0.25, 0.1)
#: A box is in the spawn area when x is in the workspace and y in this range.
SPAWN_Y = (-0.5, 0.0)
#: A slot is taken when a box centre is this close to it, in xy and in z (m).
SLOT_TOL = 0.02


def pallet_parts() -> list[Box]:
    """The pallet's collision: one block between PALLET_BOTTOM and PALLET_TOP, in a frame at
    the pallet's centre at z = 0."""
    sx, sy = PALLET_SIZE
    h = (PALLET_TOP - PALLET_BOTTOM) / 2
    return [Box((sx / 2, sy / 2, h), (0.0, 0.0, PALLET_BOTTOM + h))]


def pallet_visual_parts() -> list[Box]:
    """The pallet as drawn: top boards, stringers and bottom boards (same frame)."""
    sx, sy = PALLET_SIZE
    z_top, z_bottom = PALLET_TOP - BOARD / 2, PALLET_BOTTOM + BOARD / 2
    z_mid, h_mid = (PALLET_TOP + PALLET_BOTTOM) / 2, (PALLET_TOP - PALLET_BOTTOM) / 2 - BOARD
    boards = [Box(((x1 - x0) / 2, sy / 2, BOARD / 2), ((x0 + x1) / 2, 0.0, z)) for boards, z in
              ((TOP_BOARDS, z_top), (BOTTOM_BOARDS, z_bottom)) for x0, x1 in boards]
    return boards + [Box((sx / 2, STRINGER / 2, h_mid), (0.0, y, z_mid)) for y in STRINGERS_Y]


def stack_slots(end_gap: float = GAP, side_gap: float = GAP) -> list[np.ndarray]:
    """(x, y, z, yaw) of the 18 box slots in the pallet's frame, in building order (bottom
    layer first), ``end_gap`` between the boxes' ends and ``side_gap`` between their long
    sides (m). As in Ravens, even layers have the boxes' long sides along y, odd ones along x."""
    lx, sy, sz = BOX_SIZE
    slots = []
    for k in range(STACK_DIM[2]):
        along = [(i - 0.5) * (lx + end_gap) for i in range(2)]
        across = [(j - 1) * (sy + side_gap) for j in range(3)]
        z = PALLET_TOP + (k + 0.5) * sz
        for a in along:
            for b in across:
                slots.append(np.array([b, a, z, math.pi / 2]) if k % 2 == 0 else np.array([a, b, z, 0.0]))
    return slots


class PalletizingBoxes(Task):
    name = "palletizing-boxes"
    #: ground-truth state (etn.state): the boxes (absent until spawned); the pallet
    state_slots = (("objects", 18), ("fixtures", 1))
    max_steps = 30

    def reset(self, world, rng):
        super().reset(world, rng)
        self.reserve(PALLET_POSE, PALLET_SIZE)
        make_body(world, pallet_parts(), (*PALLET_POSE[:2], 0.0), yaw=PALLET_POSE[2], color=shapes.PALLET_WOOD,
                  fixed=True, visual_parts=pallet_visual_parts())
        self.slots = [s + np.array([*PALLET_POSE[:2], 0.0, PALLET_POSE[2]]) for s in stack_slots()]
        self.boxes = []
        for i in range(len(self.slots)):  # out of sight, resting on the ground, until spawned
            hidden = (10.0 + 0.15 * (i % 6), 0.15 * (i // 6), BOX_SIZE[2] / 2)
            box = make_body(world, [Box(tuple(s / 2 for s in BOX_SIZE))], hidden, color=shapes.random_brown(rng))
            self.sizes[box] = BOX_SIZE
            self.boxes.append(box)
        self.waiting = list(self.boxes)
        n = len(self.boxes)
        targets = [(s[0], s[1], s[3]) for s in self.slots]
        self.goals.append(Goal(self.boxes, [math.pi] * n, np.ones((n, n)), targets, metric="zone",
                               zone_pose=PALLET_POSE, zone_size=ZONE_SIZE))
        self._spawn(world)

    def _spawn(self, world) -> None:
        box = self.waiting.pop(0)
        quat = world.p.getQuaternionFromEuler([0, 0, self.rng.uniform(0, 2 * math.pi)])
        world.p.resetBasePositionAndOrientation(box, SPAWN_XYZ, quat)
        world.p.resetBaseVelocity(box, [0, 0, 0], [0, 0, 0])
        # A waiting box may have been put to sleep (World.sleep_resting); teleporting does
        # not wake it, and asleep it would hang in the air until the arm came near.
        world.p.changeDynamics(box, -1, activationState=world.p.ACTIVATION_STATE_WAKE_UP)

    def _in_spawn_area(self, world, box) -> bool:
        x, y, _ = world.pose(box)[0]
        return 0.25 <= x <= 0.75 and SPAWN_Y[0] <= y <= SPAWN_Y[1]

    def after_step(self, world):
        if not self.waiting:  # the last box has had its step: the episode ends
            self.goals = []
            return False
        if any(self._in_spawn_area(world, b) for b in self.boxes):
            return False
        self._spawn(world)
        return True

    def _slot_taken(self, world, slot) -> bool:
        for box in self.boxes:
            pos = world.pose(box)[0]
            if math.hypot(pos[0] - slot[0], pos[1] - slot[1]) < SLOT_TOL and abs(pos[2] - slot[2]) < SLOT_TOL:
                return True
        return False

    def oracle(self, world, rng):
        """The next free slot, in building order, for a spawned box that is on no slot."""
        if not self.goals:
            return None
        free = [s for s in self.slots if not self._slot_taken(world, s)]
        spawned = [b for b in self.boxes if b not in self.waiting]
        loose = [b for b in spawned if not any(
            math.hypot(*(world.pose(b)[0][:2] - s[:2])) < SLOT_TOL and abs(world.pose(b)[0][2] - s[2]) < SLOT_TOL
            for s in self.slots)]
        if not free or not loose:
            return None
        segmentation = self.segmentation(world)
        for box in loose:
            pixels = self.pick_pixels(world, box, segmentation == box)
            if len(pixels):
                slot = free[0]
                return self.place_action(rng, pixels, planar_pose(world, box), (slot[0], slot[1], slot[3]),
                                         math.pi)
        return None
