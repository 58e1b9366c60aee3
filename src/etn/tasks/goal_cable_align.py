"""goal-cable-align: lay the 20-bead rope along the straight line the goal image shows (2 cm).

As Seita et al.'s ``cable-line-notarget``: the scene has the rope only; the goal image shows
it laid straight at a random pose, bead i on the i-th of 20 points evenly spread along the
line, counted from either end. Reward: the share of beads within 2 cm of their points (as
manipulating-rope, whose rope, drag primitive and oracle this task uses).
"""

from __future__ import annotations

import numpy as np

from etn.sim import shapes
from etn.tasks.base import Goal, compose
from etn.tasks.manipulating_rope import ManipulatingRope


class GoalCableAlign(ManipulatingRope):
    name = "goal-cable-align"
    #: ground-truth state (etn.state): the beads (the goal is in the goal image)
    state_slots = (("objects", shapes.ROPE_BEADS),)
    max_steps = 20
    goal_conditioned = True

    def reset(self, world, rng):
        super(ManipulatingRope, self).reset(world, rng)
        length = shapes.ROPE_LENGTH
        line = self.scene_pose(rng, (length + 0.02, 0.03), "goal line")
        start = self.scene_pose(rng, (0.1, 0.1), "rope")
        beads = shapes.rope(world, (start[0], start[1], shapes.BEAD_HALF))
        n = len(beads)
        targets = [compose(line, (-length / 2 + (i + 0.5) * length / n, 0.0, 0.0)) for i in range(n)]
        matches = np.eye(n) + np.eye(n)[::-1]
        self.goals.append(Goal(beads, [0.0] * n, matches, targets, pos_eps=0.02, rotations=False))
        self.goal_arrangement = [(b, t, shapes.BEAD_HALF) for b, t in zip(beads, targets)]
