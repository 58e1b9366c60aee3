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
#: Plausible heights (metres above the table): a little below it (sensor noise, a table
#: that is not quite flat) up to the top of the workspace bounds plus ``HEIGHT_MARGIN``.
MIN_HEIGHT = -0.01
HEIGHT_MARGIN = 0.05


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


# --------------------------------------------------------------------------- checks
def as_pixel_size(value, what: str = "pixel_size") -> float:
    """``value`` as a positive, finite number of metres per cell, else ``ValueError`` naming ``what``."""
    try:
        if value is None or isinstance(value, (str, bytes, bool)) or np.ndim(value) != 0:
            raise TypeError
        ps = float(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number (metres per cell), got {value!r}") from None
    if not np.isfinite(ps) or ps <= 0:
        raise ValueError(f"{what} must be a positive number of metres, got {ps}")
    return ps


def as_bounds(value, what: str = "bounds") -> np.ndarray:
    """``value`` as finite (3, 2) float64 bounds with min < max per row, else ``ValueError`` naming ``what``."""
    try:
        if value is None or isinstance(value, (str, bytes)):
            raise TypeError
        b = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a (3, 2) array of numbers, got {value!r}") from None
    if b.shape != (3, 2):
        raise ValueError(f"{what} must have shape (3, 2) ([[x0, x1], [y0, y1], [z0, z1]]), got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError(f"{what} must be finite, got {b.tolist()}")
    if not np.all(b[:, 0] < b[:, 1]):
        raise ValueError(f"{what} need min < max in every row, got {b.tolist()}")
    return b


def check_heights(depth: np.ndarray, z_max: float, what: str = "'depth'") -> None:
    """Raise ``ValueError`` unless every height of ``depth`` lies in [MIN_HEIGHT, z_max + HEIGHT_MARGIN].

    ``depth`` holds finite heights above the table top in metres (check finiteness first).
    The message names ``what`` and hints at the usual mistake: millimetres, a flipped sign,
    or distances from the camera or the floor instead of heights above the table.
    """
    lo, hi = float(np.min(depth)), float(np.max(depth))
    top = float(z_max) + HEIGHT_MARGIN
    if lo >= MIN_HEIGHT and hi <= top:
        return
    if hi > top:
        if float(np.median(depth)) > top:
            hint = "most cells are far above the table: heights must be measured from the table top, " \
                   "not distances from the camera or the floor"
        elif hi <= 1000 * top and lo >= 1000 * MIN_HEIGHT:
            hint = "they look like millimetres: divide by 1000"
        else:
            hint = "some cells are far above the workspace: check the camera calibration"
        raise ValueError(f"{what} reaches {hi:.4g} m, above the workspace top {top:.3g} m; {hint}")
    if float(np.median(depth)) < MIN_HEIGHT or abs(lo) > abs(hi):
        hint = "they look negated: heights are positive upwards from the table top"
    else:
        hint = "subtract the table's height, so that the table reads 0"
    raise ValueError(f"{what} goes down to {lo:.4g} m, below the table ({MIN_HEIGHT} m); {hint}")


def check_grid(bounds: np.ndarray, pixel_size: float, what: str = "bounds") -> tuple[int, int]:
    """(rows, cols) of the heightmap of ``bounds`` at ``pixel_size``; ``ValueError`` unless the
    x and y extents are whole numbers of cells (so every cell has the same size)."""
    b = np.asarray(bounds, dtype=np.float64)
    for axis, name in ((1, "y"), (0, "x")):
        cells = (b[axis, 1] - b[axis, 0]) / pixel_size
        if abs(cells - round(cells)) > 1e-6 or round(cells) < 1:
            raise ValueError(f"{what}' {name} extent {b[axis, 1] - b[axis, 0]:.6g} m is not a whole number of "
                             f"{pixel_size:.6g} m cells ({cells:.4g})")
    return heightmap_shape(b, pixel_size)
