"""packing-boxes: pack the boxes into a brown container that they fill exactly.

As Ravens' ``ravens/tasks/packing_boxes.py``: the container's size DIM, measured between
its walls' centre lines, is random (x, y 5-30 cm; 5 cm high, walls 2 mm thick). The
area 1 cm inside DIM is cut by a random k-d partition into boxes 5 cm high (every side
at least 4.5 cm unless the container is smaller, 1 cm between boxes), which are
scattered with random poses. Zone metric: the share of the boxes' points inside DIM.
The oracle puts each box on its slot of the partition.
"""

from __future__ import annotations

import math

import numpy as np

from etn.sim import shapes
from etn.sim.objects import Box, make_body
from etn.tasks.base import Goal, Task, compose

#: Container: range of DIM (between the walls' centre lines), wall height and
#: thickness, floor thickness (m) (``container/container-template.urdf``).
SIDE_RANGE = (0.05, 0.3)
HEIGHT, WALL, FLOOR = 0.05, 0.002, 0.002
#: The boxes fill DIM less this margin on every side (m), 5 cm high.
INSET = 0.01
#: Boxes: a side longer than twice MIN_SIDE may be cut, at least MIN_SIDE from either
#: end; the two halves are MARGIN apart (m).
MIN_SIDE, MARGIN = 0.05, 0.01
BOX_COLORS = ("blue", "red", "green", "orange", "yellow", "purple", "pink", "cyan", "gray")
#: Scenes whose boxes do not all fit on the table are drawn again (a new container).
MAX_TRIES = 20


def kd_partition(rng, lo, hi, min_side: float = MIN_SIDE, margin: float = MARGIN) -> list[tuple]:
    """Split the rectangle [lo, hi] (2-d, m) recursively into cells (lo, hi), Ravens' rule.

    A side longer than ``2 min_side`` may be cut (one of the long sides, uniformly) at a
    point at least ``min_side`` from either end; the two halves are ``margin`` apart, so
    no cell side is shorter than ``min_side - margin / 2``.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    axes = np.flatnonzero(hi - lo > 2 * min_side)
    if len(axes) == 0:
        return [(lo, hi)]
    axis = int(rng.choice(axes))
    cut = rng.uniform(lo[axis] + min_side, hi[axis] - min_side)
    hi_a, lo_b = hi.copy(), lo.copy()
    hi_a[axis], lo_b[axis] = cut - margin / 2, cut + margin / 2
    return kd_partition(rng, lo, hi_a, min_side, margin) + kd_partition(rng, lo_b, hi, min_side, margin)


def container_parts(dx: float, dy: float) -> list[Box]:
    """A floor and four walls centred on the sides of a dx x dy rectangle at the origin."""
    hx, hy, z, t = dx / 2, dy / 2, HEIGHT / 2, WALL / 2
    return [Box((hx + t, hy + t, FLOOR / 2), (0.0, 0.0, FLOOR / 2)),
            Box((t, hy + t, z), (hx, 0.0, z)), Box((t, hy + t, z), (-hx, 0.0, z)),
            Box((hx - t, t, z), (0.0, hy, z)), Box((hx - t, t, z), (0.0, -hy, z))]


class PackingBoxes(Task):
    name = "packing-boxes"
    #: ground-truth state (etn.state): the boxes (at most 5 x 5 cells of the partition); the container
    state_slots = (("objects", 25), ("fixtures", 1))
    max_steps = 20

    def reset(self, world, rng):
        super().reset(world, rng)
        for _ in range(MAX_TRIES):
            self._occupied[:] = False
            size = rng.uniform(SIDE_RANGE[0], SIDE_RANGE[1], 2)
            container = self.random_pose(rng, (size[0] + WALL, size[1] + WALL))
            inner = size / 2 - INSET
            cells = kd_partition(rng, -inner, inner)
            poses = [self.random_pose(rng, tuple(hi - lo)) for lo, hi in cells]
            if container is not None and all(p is not None for p in poses):
                break
        else:
            raise RuntimeError(f"{self.name}: no scene fits the table in {MAX_TRIES} tries")
        make_body(world, container_parts(*size), container[:2], yaw=container[2], color=shapes.rgba("brown"),
                  fixed=True)
        boxes, targets = [], []
        for (lo, hi), pose in zip(cells, poses):
            extent = (*(hi - lo), HEIGHT)
            color = BOX_COLORS[int(rng.integers(len(BOX_COLORS)))]
            box = shapes.box(world, pose[:2], extent, pose[2], color=color)
            self.sizes[box] = extent
            boxes.append(box)
            targets.append(compose(container, (*((lo + hi) / 2), 0.0)))
        n = len(boxes)
        self.goals.append(Goal(boxes, [math.pi] * n, np.eye(n), targets, metric="zone",
                               zone_pose=container, zone_size=tuple(size)))
