"""goal-block-insertion: put the red L block where the goal image shows it (1 cm, 15 deg).

As Seita et al.'s goal-conditioned insertion (deformable-ravens ``insertion-goal``): the
scene has the block only, no fixture; the goal image shows the block alone at another
random pose, which is the target.
"""

from __future__ import annotations

import math

from etn.sim import shapes
from etn.tasks.base import Goal, Task


class GoalBlockInsertion(Task):
    name = "goal-block-insertion"
    #: ground-truth state (etn.state): the block (its goal pose is in the goal image)
    state_slots = (("objects", 1),)
    max_steps = 3
    goal_conditioned = True

    def reset(self, world, rng):
        super().reset(world, rng)
        target = self.scene_pose(rng, shapes.ell_parts(), "goal pose")
        pose = self.scene_pose(rng, shapes.ell_parts(), "block")
        block = shapes.ell_block(world, pose[:2], pose[2], color="red")
        self.goals.append(Goal([block], [2 * math.pi], [[1]], [target]))
        self.goal_arrangement = [(block, target, None)]
