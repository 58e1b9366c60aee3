"""stack-block-pyramid: build a 3-2-1 pyramid of 4 cm blocks on a stand.

Three goals in order, each block worth 1/6: the bottom row (purple, blue, green in
any of 3 slots), the middle row (yellow, orange), the top (red); 1 cm, 15 deg,
blocks symmetric under quarter turns.
"""

from __future__ import annotations

import math

from etn.sim import shapes
from etn.tasks.base import Goal, Task, compose

COLORS = ("purple", "blue", "green", "yellow", "orange", "red")
#: Slot (x, y) on the stand's frame: bottom row, middle row, top.
ROWS = (((0, -0.05), (0, 0), (0, 0.05)), ((0, -0.025), (0, 0.025)), ((0, 0),))


class StackBlockPyramid(Task):
    name = "stack-block-pyramid"
    #: ground-truth state (etn.state): the blocks in COLORS order; the stand's 3 tiles
    state_slots = (("objects", 6), ("fixtures", 3))
    max_steps = 12

    def reset(self, world, rng):
        super().reset(world, rng)
        base = self.scene_pose(rng, shapes.STAND_SIZE, "stand")
        shapes.stand(world, base[:2], base[2])
        blocks = []
        for color in COLORS:
            pose = self.scene_pose(rng, (shapes.BLOCK_SIZE,) * 2, "block")
            blocks.append(shapes.block(world, pose[:2], pose[2], color=color))
        start = 0
        for row, reward in zip(ROWS, (1 / 2, 1 / 3, 1 / 6)):
            n = len(row)
            targets = [compose(base, (x, y, 0.0)) for x, y in row]
            self.goals.append(Goal(blocks[start:start + n], [math.pi / 2] * n, [[1] * n] * n, targets,
                                   max_reward=reward))
            start += n
