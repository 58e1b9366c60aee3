"""goal-four-blocks: move four blocks to the poses the goal image shows (1 cm, 15 deg each).

As Seita et al.'s ``block-notarget``, with four blocks: no target zones in the scene; the
goal image shows each block (its own colour) at another random pose. Each block on its
target is worth 1/4; blocks are symmetric under quarter turns.
"""

from __future__ import annotations

import math

from etn.sim import shapes
from etn.tasks.base import Goal, Task

COLORS = ("red", "green", "blue", "yellow")


class GoalFourBlocks(Task):
    name = "goal-four-blocks"
    #: ground-truth state (etn.state): the blocks (the goal is in the goal image)
    state_slots = (("objects", 4),)
    max_steps = 8
    goal_conditioned = True

    def reset(self, world, rng):
        super().reset(world, rng)
        footprint = (shapes.BLOCK_SIZE,) * 2
        targets = [self.scene_pose(rng, footprint, "goal pose") for _ in COLORS]
        blocks = []
        for color in COLORS:
            pose = self.scene_pose(rng, footprint, "block")
            blocks.append(shapes.block(world, pose[:2], pose[2], color=color))
        n = len(blocks)
        self.goals.append(Goal(blocks, [math.pi / 2] * n, [[int(i == j) for j in range(n)] for i in range(n)], targets))
        self.goal_arrangement = [(b, t, None) for b, t in zip(blocks, targets)]
