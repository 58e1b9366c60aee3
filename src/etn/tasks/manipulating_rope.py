"""manipulating-rope: lay a 20-bead rope along the open side of a 3-sided square (2 cm).

The outline (visual only) has the rope's length as its side. Bead i's target is the
i-th of 20 points evenly spread along the open side, counted from either corner
(matches = identity + anti-identity, as in Ravens). The rope starts as a vertical
column at a random spot and collapses onto the table before the episode starts.
The oracle drags the bead farthest from its nearest target onto it, turning nothing;
unlike Ravens' oracle it keeps to one direction, the one the rope lies closer to (its
targets mixing both directions cannot all be reached by a rope).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from etn.sim import shapes
from etn.sim.drag import pick_drag
from etn.tasks.base import Goal, Task, compose, planar_pose


class ManipulatingRope(Task):
    name = "manipulating-rope"
    #: ground-truth state (etn.state): the beads in rope order; the outline
    state_slots = (("objects", shapes.ROPE_BEADS), ("fixtures", 1))
    max_steps = 20
    #: Ravens drags the rope: lifted 2 cm only, slowly (``etn.sim.drag``).
    primitive = staticmethod(pick_drag)
    #: 20 beads and 19 links make the constraint solver most of a step's cost; 10
    #: iterations (PyBullet's default is 50) keep the oracle's success and the links'
    #: stretch (tests/tasks/test_tasks_more.py) while making a step ~2.5x cheaper.
    solver_iterations = 10

    def reset(self, world, rng):
        super().reset(world, rng)
        side = shapes.ROPE_LENGTH
        square = self.scene_pose(rng, (side + 0.01, side + 0.01), "square")
        shapes.square_outline(world, square[:2], square[2])
        start = self.scene_pose(rng, (0.1, 0.1), "rope")
        beads = shapes.rope(world, (start[0], start[1], shapes.BEAD_HALF))
        n = len(beads)
        targets = [compose(square, (side / 2, -side / 2 + (i + 0.5) * side / n, 0.0)) for i in range(n)]
        matches = np.eye(n) + np.eye(n)[::-1]
        self.goals.append(Goal(beads, [0.0] * n, matches, targets, pos_eps=0.02, rotations=False))

    def oracle(self, world, rng):
        if not self.goals:
            return None
        goal = self.goals[0]
        n = len(goal.objects)
        xy = np.array([planar_pose(world, b)[:2] for b in goal.objects])
        orders = (np.arange(n), np.arange(n)[::-1])  # bead i to target i, or to target n-1-i
        costs = [np.linalg.norm(xy - goal.targets[order, :2], axis=1).sum() for order in orders]
        matches = np.eye(n) if costs[0] <= costs[1] else np.eye(n)[::-1]
        return self.goal_oracle(world, rng, dataclasses.replace(goal, matches=matches))
