"""towers-of-hanoi: move the 3 disks from peg 0 to peg 2, one optimal move at a time.

Seven goals in the fixed order of the optimal solution, each a disk onto a peg and
worth 1/7 (1 cm, rotation ignored). The disks are rings that slide onto the pegs.
"""

from __future__ import annotations

import numpy as np

from etn import geometry
from etn.sim import shapes
from etn.tasks.base import Goal, Task, compose, planar_pose

COLORS = ("red", "yellow", "green")  # smallest to largest, Ravens' hanoi/disk0-2.urdf
#: Grasp this far (m) from a disk's centre at least, so the cup stays clear of the peg
#: through the hole ...
PICK_MIN_RADIUS = 0.019
#: ... and this far inside its rim at least.
PICK_RIM_MARGIN = 0.003


def hanoi_moves(n: int, source: int = 0, spare: int = 1, target: int = 2) -> list[tuple[int, int]]:
    """The optimal solution as (disk, peg) moves, disk 0 the smallest."""
    if n == 0:
        return []
    return (hanoi_moves(n - 1, source, target, spare) + [(n - 1, target)]
            + hanoi_moves(n - 1, spare, source, target))


class TowersOfHanoi(Task):
    name = "towers-of-hanoi"
    #: ground-truth state (etn.state): the disks, smallest first; the stand's tiles
    state_slots = (("objects", 3), ("fixtures", 3))
    max_steps = 14

    def reset(self, world, rng):
        super().reset(world, rng)
        stand = self.scene_pose(rng, shapes.HANOI_BASE, "stand")
        shapes.hanoi_stand(world, stand[:2], stand[2])
        x, y, _ = compose(stand, (*shapes.hanoi_peg_xy(0), 0.0))
        self.disks = []
        for level, size in enumerate((2, 1, 0)):  # largest at the bottom of peg 0
            z = shapes.HANOI_BASE[2] + shapes.HANOI_DISK_THICKNESS * (level + 0.5) + 5e-4 * (level + 1)
            self.disks.insert(0, shapes.hanoi_disk(world, (x, y, z), size, yaw=float(rng.uniform(0, 2 * np.pi)),
                                                   color=COLORS[size]))
        pegs = [compose(stand, (*shapes.hanoi_peg_xy(k), 0.0)) for k in range(3)]
        moves = hanoi_moves(len(self.disks))
        for disk, peg in moves:
            self.goals.append(Goal([self.disks[disk]], [0.0], [[1]], [pegs[peg]], max_reward=1 / len(moves)))

    def pick_pixels(self, world, body, mask):
        """Visible cells of the disk's ring between PICK_MIN_RADIUS from its centre and
        PICK_RIM_MARGIN inside its rim."""
        cells = np.argwhere(mask)
        if len(cells) == 0:
            return cells
        x, y, _ = planar_pose(world, body)
        xy = geometry.BOUNDS[:2, 0] + (cells[:, ::-1] + 0.5) * geometry.PIXEL_SIZE  # cell centres
        r = np.hypot(xy[:, 0] - x, xy[:, 1] - y)
        rim = shapes.HANOI_DISK_RADII[self.disks.index(body)]
        return cells[(r >= PICK_MIN_RADIUS) & (r <= rim - PICK_RIM_MARGIN)]
