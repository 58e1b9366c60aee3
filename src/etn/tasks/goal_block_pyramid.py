"""goal-block-pyramid: build the 3-2-1 pyramid the goal image shows (no stand in the scene).

Six 4 cm blocks scattered; the goal image shows them stacked as stack-block-pyramid's
pyramid (bottom row purple, blue, green in any of its 3 slots, then yellow, orange, then
red) at a random pose on the table. Three goals in order worth 1/2, 1/3, 1/6; 1 cm, 15 deg,
blocks symmetric under quarter turns.
"""

from __future__ import annotations

import math

from etn.sim import shapes
from etn.tasks.base import Goal, Task, compose
from etn.tasks.stack_block_pyramid import COLORS, ROWS

#: The pyramid's footprint (m): that of stack-block-pyramid's stand.
BASE = shapes.STAND_SIZE[:2]


class GoalBlockPyramid(Task):
    name = "goal-block-pyramid"
    #: ground-truth state (etn.state): the blocks (the goal is in the goal image)
    state_slots = (("objects", 6),)
    max_steps = 12
    goal_conditioned = True

    def reset(self, world, rng):
        super().reset(world, rng)
        base = self.scene_pose(rng, BASE, "goal pyramid")
        blocks = []
        for color in COLORS:
            pose = self.scene_pose(rng, (shapes.BLOCK_SIZE,) * 2, "block")
            blocks.append(shapes.block(world, pose[:2], pose[2], color=color))
        start = 0
        for level, (row, reward) in enumerate(zip(ROWS, (1 / 2, 1 / 3, 1 / 6))):
            n = len(row)
            targets = [compose(base, (x, y, 0.0)) for x, y in row]
            self.goals.append(Goal(blocks[start:start + n], [math.pi / 2] * n, [[1] * n] * n, targets,
                                   max_reward=reward))
            height = (level + 0.5) * shapes.BLOCK_SIZE
            self.goal_arrangement += [(b, t, height) for b, t in zip(blocks[start:start + n], targets)]
            start += n
