"""align-box-corner: push a random box into the corner drawn by a green L marker.

The box (x, y 5-15 cm, z 1-6 cm) is aligned in any of 4 poses: the marker's, its
180-degree flip, and the two with the box's sides swapped (1 cm, 15 deg).
"""

from __future__ import annotations

import math

from etn.sim import shapes
from etn.tasks.base import Goal, Task, compose


class AlignBoxCorner(Task):
    name = "align-box-corner"
    #: ground-truth state (etn.state): the box; the corner marker
    state_slots = (("objects", 1), ("fixtures", 1))
    max_steps = 3
    #: The box's (x, y, z) size is drawn uniformly between these (m).
    SIZE_LOW, SIZE_HIGH = (0.05, 0.05, 0.01), (0.15, 0.15, 0.06)

    def reset(self, world, rng):
        super().reset(world, rng)
        size = rng.uniform(self.SIZE_LOW, self.SIZE_HIGH)
        sx, sy = size[0], size[1]
        corner = self.scene_pose(rng, (sx + 0.02, sy + 0.02), "corner")  # box + marker
        shapes.corner_marker(world, corner[:2], size, corner[2])
        pose = self.scene_pose(rng, (sx, sy), "box")
        box = shapes.box(world, pose[:2], size, pose[2], color=shapes.random_brown(rng))
        # Sides swapped: turned by 90 (or 270) degrees, shifted so that its (+x, +y)
        # corner still meets the marker's corner.
        shift = ((sx - sy) / 2, (sy - sx) / 2)
        targets = [corner, compose(corner, (0, 0, math.pi)),
                   compose(corner, (*shift, math.pi / 2)), compose(corner, (*shift, 3 * math.pi / 2))]
        self.goals.append(Goal([box], [2 * math.pi], [[1, 1, 1, 1]], targets))
