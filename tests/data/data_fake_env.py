"""A tiny stand-in for ``etn.env.EtnEnv`` so the generator's bookkeeping tests need no physics.

It is an ``etn.demos.DemoEnv``, like the real env: ``reset(seed=)``, ``step``,
``oracle_action``, ``max_steps`` and ``renderer``.

Like the real env, an episode depends only on the seed (the scene on ``reset(seed)``,
the oracle on the global ``np.random`` that the generator seeds). Seeds with
``seed % 3 == 1`` fail (total reward 0.5); the others succeed in 1 + seed % 2 steps.
"""

from __future__ import annotations

import numpy as np

from etn.geometry import BOUNDS, HEIGHTMAP_SHAPE, PIXEL_SIZE


class FakeEnv:
    max_steps = 3
    renderer = "fake"

    def __init__(self, task: str = "fake-task", split: str = "train"):
        self.task_name, self.split = task, split
        self.t = 0
        self.seed = None

    def _obs(self):
        rng = np.random.default_rng([self.seed, self.t])
        color = np.zeros(HEIGHTMAP_SHAPE + (3,), np.uint8)
        color[..., 0] = rng.integers(0, 255)
        color[100:140, 50:90] = (200, 30, 30)
        depth = np.zeros(HEIGHTMAP_SHAPE, np.float32)
        depth[100:140, 50:90] = 0.04 + 0.001 * self.t
        return {"color": color, "depth": depth, "pixel_size": PIXEL_SIZE, "bounds": BOUNDS.copy()}

    def reset(self, seed=None):
        self.seed, self.t = int(seed), 0
        self.n_needed = 1 + self.seed % 2
        return self._obs(), {}

    def oracle_action(self):
        x, y = np.random.uniform(0.3, 0.7), np.random.uniform(-0.4, 0.4)
        return {"pick": (x, y, 0.0), "place": (0.5, 0.1 * self.t, np.random.uniform(-np.pi, np.pi))}

    def step(self, action):
        self.t += 1
        done = self.t >= self.n_needed
        if not done:
            reward = 0.0
        else:
            reward = 0.5 if self.seed % 3 == 1 else 1.0
        return self._obs(), reward, done, False, {}


def make(task: str, split: str) -> FakeEnv:
    return FakeEnv(task, split)
