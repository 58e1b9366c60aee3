"""assembling-kits: put 5 shapes into the matching silhouettes on a kit board (1 cm, 15 deg).

The fixed board (0.28 x 0.2 m) shows 5 dark silhouettes of shapes drawn (with
replacement) from the split's shapes at random yaws: ``task.mode`` "train" uses shapes
0-13 and "test" shapes 14-19 of ``etn.sim.kit_shapes``. The 5 objects are the same
shapes, scattered; an object may go to any silhouette of its shape, modulo the shape's
rotational symmetry.
"""

from __future__ import annotations

import math

from etn.sim import kit_shapes, shapes
from etn.sim.objects import Box, make_body
from etn.tasks.base import Goal, Task, compose

#: The kit board: x, y, z extent (m).
KIT_SIZE = (0.28, 0.2, 0.006)
#: Silhouette centres in the board's frame (m).
SLOTS = ((-0.09, 0.045), (0.0, 0.045), (0.09, 0.045), (-0.045, -0.045), (0.045, -0.045))
SILHOUETTE_RGBA = (0.08, 0.08, 0.08, 1.0)
OBJECT_COLORS = ("purple", "blue", "green", "yellow", "orange", "red", "pink", "cyan")


class AssemblingKits(Task):
    name = "assembling-kits"
    max_steps = 10

    def reset(self, world, rng):
        super().reset(world, rng)
        if self.mode not in kit_shapes.SPLITS:
            raise ValueError(f"{self.name}: mode must be one of {sorted(kit_shapes.SPLITS)}, got {self.mode!r}")
        kit = self.scene_pose(rng, KIT_SIZE[:2], "kit")
        sx, sy, sz = KIT_SIZE
        make_body(world, [Box((sx / 2, sy / 2, sz / 2))], kit[:2], yaw=kit[2], color=shapes.rgba("gray"),
                  fixed=True)
        indices = rng.choice(kit_shapes.SPLITS[self.mode], len(SLOTS))
        targets = []
        for (x, y), k in zip(SLOTS, indices):
            target = compose(kit, (x, y, rng.uniform(0.0, 2 * math.pi)))
            outline = kit_shapes.silhouette_parts(kit_shapes.shape(k)[1])
            make_body(world, outline, (target[0], target[1], sz + 0.0005), yaw=target[2], color=SILHOUETTE_RGBA,
                      collision=False)
            targets.append(target)
        objects, symmetries = [], []
        for k in indices:
            _, parts, symmetry = kit_shapes.shape(k)
            pose = self.scene_pose(rng, parts, "object")
            color = OBJECT_COLORS[int(rng.integers(len(OBJECT_COLORS)))]
            objects.append(make_body(world, parts, pose[:2], yaw=pose[2], color=shapes.rgba(color)))
            symmetries.append(symmetry)
        self.shape_indices = [int(k) for k in indices]
        self.goals.append(Goal(objects, symmetries, indices[:, None] == indices[None, :], targets))
