"""place-red-in-green: each red block into a green bowl (5 cm, rotation ignored).

1-3 fixed green bowls, 1..n_bowls red blocks and up to 10 movable distractors, each a
block or a bowl at random; their colours cycle through Ravens' palette without red (for
blocks) or green (for bowls), distractor k taking colour k (``ravens/tasks/place_red_in_green.py``).
"""

from __future__ import annotations

from etn.sim import shapes
from etn.tasks.base import Goal, Task

N_DISTRACTORS = 10
#: Ravens' palette order (``ravens/utils/utils.py``), which the distractors cycle through.
PALETTE = ("blue", "red", "green", "orange", "yellow", "purple", "pink", "cyan", "brown", "gray")


class PlaceRedInGreen(Task):
    name = "place-red-in-green"
    #: ground-truth state (etn.state): red blocks; green bowls; distractors
    state_slots = (("objects", 3), ("fixtures", 3), ("others", N_DISTRACTORS))
    max_steps = 10

    def reset(self, world, rng):
        super().reset(world, rng)
        n_bowls = int(rng.integers(1, 4))
        n_blocks = int(rng.integers(1, n_bowls + 1))
        bowl_parts = shapes.bowl_parts()
        block_size = (shapes.BLOCK_SIZE,) * 2
        bowls = [self.scene_pose(rng, bowl_parts, "bowl") for _ in range(n_bowls)]
        for pose in bowls:
            shapes.bowl(world, pose[:2], pose[2], color="green", fixed=True)
        blocks = []
        for _ in range(n_blocks):
            pose = self.scene_pose(rng, block_size, "block")
            blocks.append(shapes.block(world, pose[:2], pose[2], color="red"))

        for k in range(N_DISTRACTORS):  # skipped when the table is full
            is_block = rng.random() > 0.5
            palette = [c for c in PALETTE if c != ("red" if is_block else "green")]
            color = palette[k % len(palette)]
            pose = self.random_pose(rng, block_size if is_block else bowl_parts)
            if pose is None:
                continue
            if is_block:
                shapes.block(world, pose[:2], pose[2], color=color)
            else:
                shapes.bowl(world, pose[:2], pose[2], color=color, fixed=False)

        self.goals.append(Goal(blocks, [0.0] * n_blocks, [[1] * n_bowls] * n_blocks, bowls,
                               pos_eps=0.05))
