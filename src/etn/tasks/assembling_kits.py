"""assembling-kits: put 5 shapes into the matching silhouettes on a kit board (1 cm, 15 deg).

The fixed brown board (0.28 x 0.2 x 0.005 m) shows 5 dark silhouettes of shapes drawn
(with replacement) from the split's shapes at random yaws: ``task.mode`` "train" uses
shapes 0-13 and "test" shapes 14-19 of ``etn.sim.kit_shapes``. The 5 objects are the
same shapes, scattered, coloured by their slot: purple, blue, green, yellow, red. An
object may go to any silhouette of its shape, modulo the shape's rotational symmetry.

Ravens' dimensions (google-research/ravens, ``ravens/tasks/assembling_kits.py``):

* the board: ``ravens/environments/assets/kitting/kit.urdf``, a 0.28 x 0.2 x 0.005 box,
  brown, its top at z = 0.005;
* the silhouettes: ``ravens/environments/assets/kitting/object-template.urdf`` filled
  with the shape's OBJ scaled (0.003, 0.003, 0.0001), so 0.002 thick, posed at z 0.0014
  in the board's frame: world z 0.0039 ... 0.0059, 0.9 mm proud of the board's top,
  colour (0.2, 0.2, 0.2). Ours are visual only (Ravens' collide, as their convex hull);
* the objects: the same template with scale (0.003, 0.003, 0.001), 2 cm tall
  (``etn.sim.kit_shapes.HEIGHT``), coloured by slot index from ``COLORS``.
"""

from __future__ import annotations

import math

from etn.sim import kit_shapes, shapes
from etn.sim.objects import Box, make_body
from etn.tasks.base import Goal, Task, compose

#: The kit board: x, y, z extent (m); Ravens: ravens/environments/assets/kitting/kit.urdf.
KIT_SIZE = (0.28, 0.2, 0.005)
#: The board's colour name (``etn.sim.shapes.COLORS``); Ravens: kit.urdf's material, brown.
KIT_COLOR = "brown"
#: Silhouette centres in the board's frame (m); Ravens: ravens/tasks/assembling_kits.py.
SLOTS = ((-0.09, 0.045), (0.0, 0.045), (0.09, 0.045), (-0.045, -0.045), (0.045, -0.045))
#: Silhouette thickness (m); Ravens: 20 OBJ units x the z scale 0.0001 of kitting/object-template.urdf.
SILHOUETTE_THICKNESS = 0.002
#: How far the silhouettes' top stands above the board's top (m); Ravens: slot z 0.0014 in
#: the board's frame, board centre at z 0.0025, so the top at 0.0059 on a board top of 0.005.
SILHOUETTE_PROUD = 0.0009
#: Silhouette colour; Ravens: ravens/tasks/assembling_kits.py fills the template's COLOR with it.
SILHOUETTE_RGBA = (0.2, 0.2, 0.2, 1.0)
#: Object colours by slot index (the object for slot i gets colour i); Ravens: assembling_kits.py.
OBJECT_COLORS = ("purple", "blue", "green", "yellow", "red")


class AssemblingKits(Task):
    name = "assembling-kits"
    #: ground-truth state (etn.state): the objects by slot; the board, then the silhouettes by slot
    state_slots = (("objects", len(SLOTS)), ("fixtures", 1 + len(SLOTS)))
    max_steps = 10

    def reset(self, world, rng):
        super().reset(world, rng)
        if self.mode not in kit_shapes.SPLITS:
            raise ValueError(f"{self.name}: mode must be one of {sorted(kit_shapes.SPLITS)}, got {self.mode!r}")
        kit = self.scene_pose(rng, KIT_SIZE[:2], "kit")
        sx, sy, sz = KIT_SIZE
        self.kit = make_body(world, [Box((sx / 2, sy / 2, sz / 2))], kit[:2], yaw=kit[2],
                             color=shapes.rgba(KIT_COLOR), fixed=True)
        indices = rng.choice(kit_shapes.SPLITS[self.mode], len(SLOTS))
        targets, self.silhouettes = [], []
        z = sz + SILHOUETTE_PROUD - SILHOUETTE_THICKNESS / 2  # the silhouettes' centre
        for (x, y), k in zip(SLOTS, indices):
            target = compose(kit, (x, y, rng.uniform(0.0, 2 * math.pi)))
            outline = kit_shapes.silhouette_parts(kit_shapes.shape(k)[1], SILHOUETTE_THICKNESS)
            self.silhouettes.append(make_body(world, outline, (target[0], target[1], z), yaw=target[2],
                                              color=SILHOUETTE_RGBA, collision=False))
            targets.append(target)
        objects, symmetries = [], []
        for slot, k in enumerate(indices):
            _, parts, symmetry = kit_shapes.shape(k)
            pose = self.scene_pose(rng, parts, "object")
            color = shapes.rgba(OBJECT_COLORS[slot])
            objects.append(make_body(world, parts, pose[:2], yaw=pose[2], color=color))
            symmetries.append(symmetry)
        self.shape_indices = [int(k) for k in indices]
        self.goals.append(Goal(objects, symmetries, indices[:, None] == indices[None, :], targets))
