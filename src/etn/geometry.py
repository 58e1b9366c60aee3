"""Workspace conventions shared by the simulator, the models and the policy API.

Nothing here imports PyBullet or torch, so a real robot can use it.

Frames
------
* World: metres, z up, the table top at z = 0. Yaw ``theta`` is the rotation
  about +z, counter-clockwise seen from above, in radians.
* Heightmap: arrays of shape (H, W) = (320, 160). Axis 0 (row ``u``) runs along
  world **y**, axis 1 (column ``v``) along world **x** (the Ravens convention).
  Cell ``[u, v]`` covers ``x in [x0 + v*ps, x0 + (v+1)*ps)`` and
  ``y in [y0 + u*ps, y0 + (u+1)*ps)``; its centre is
  ``x = x0 + (v + 0.5)*ps``, ``y = y0 + (u + 0.5)*ps``.

Because rows follow +y and columns +x, the (u, v) image frame is a mirror of
the (x, y) world frame: a counter-clockwise world yaw is a *clockwise*
rotation of the array as displayed. ``image_angle`` converts between them.
"""

from __future__ import annotations

import math

import numpy as np

#: Workspace bounds ``[[x_min, x_max], [y_min, y_max], [z_min, z_max]]`` in metres.
BOUNDS = np.array([[0.25, 0.75], [-0.5, 0.5], [0.0, 0.28]], dtype=np.float64)
#: Edge length of one heightmap cell in metres.
PIXEL_SIZE = 0.003125
#: Heightmap shape (rows along y, columns along x).
HEIGHTMAP_SHAPE = (320, 160)


def heightmap_shape(bounds: np.ndarray = BOUNDS, pixel_size: float = PIXEL_SIZE) -> tuple[int, int]:
    """(rows, cols) of a heightmap covering ``bounds`` at ``pixel_size``."""
    bounds = np.asarray(bounds, dtype=np.float64)
    rows = int(round((bounds[1, 1] - bounds[1, 0]) / pixel_size))
    cols = int(round((bounds[0, 1] - bounds[0, 0]) / pixel_size))
    return rows, cols


def world_to_pixel(xy, bounds: np.ndarray = BOUNDS, pixel_size: float = PIXEL_SIZE) -> tuple[int, int]:
    """World (x, y) in metres -> heightmap cell (u, v) that contains it (floor binning)."""
    x, y = float(xy[0]), float(xy[1])
    u = int(math.floor((y - bounds[1][0]) / pixel_size))
    v = int(math.floor((x - bounds[0][0]) / pixel_size))
    return u, v


def pixel_to_world(uv, bounds: np.ndarray = BOUNDS, pixel_size: float = PIXEL_SIZE) -> tuple[float, float]:
    """Heightmap cell (u, v) -> world (x, y) of the cell's centre, in metres."""
    u, v = float(uv[0]), float(uv[1])
    x = bounds[0][0] + (v + 0.5) * pixel_size
    y = bounds[1][0] + (u + 0.5) * pixel_size
    return x, y


def in_workspace(xy, bounds: np.ndarray = BOUNDS) -> bool:
    """True if world (x, y) lies inside the workspace's x/y bounds (max exclusive)."""
    return bool(bounds[0][0] <= xy[0] < bounds[0][1] and bounds[1][0] <= xy[1] < bounds[1][1])


def image_angle(world_yaw: float) -> float:
    """World yaw (CCW about +z) -> rotation angle in the (u, v) image frame.

    The image frame is mirrored, so the same physical rotation reads with the
    opposite sign; the function is its own inverse.
    """
    return -float(world_yaw)


def wrap_angle(theta: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (float(theta) + math.pi) % (2.0 * math.pi) - math.pi


def angle_to_bin(theta: float, n_bins: int, period: float = 2.0 * math.pi) -> int:
    """Nearest of ``n_bins`` equally spaced angles in [0, period) to ``theta``."""
    k = int(round((float(theta) % period) / (period / n_bins)))
    return k % n_bins


def bin_to_angle(k: int, n_bins: int, period: float = 2.0 * math.pi) -> float:
    """Angle of bin ``k`` of ``n_bins`` over ``period``, wrapped to [-pi, pi)."""
    return wrap_angle(k * period / n_bins)
