"""block-insertion: put the red L block into its L-shaped fixture (1 cm, 15 deg)."""

from __future__ import annotations

import math

from etn.sim import shapes
from etn.tasks.base import Goal, Task


class BlockInsertion(Task):
    name = "block-insertion"
    #: ground-truth state (etn.state): the L block; its fixture
    state_slots = (("objects", 1), ("fixtures", 1))
    max_steps = 3

    def reset(self, world, rng):
        super().reset(world, rng)
        fixture = self.scene_pose(rng, shapes.ell_fixture_parts(), "fixture")
        shapes.ell_fixture(world, fixture[:2], fixture[2])
        pose = self.scene_pose(rng, shapes.ell_parts(), "block")
        block = shapes.ell_block(world, pose[:2], pose[2], color="red")
        # The fixture's frame is the pose of a block sitting in its slot.
        self.goals.append(Goal([block], [2 * math.pi], [[1]], [fixture]))
