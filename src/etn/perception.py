"""Heightmaps from RGB-D cameras: the observation of a real setup, in the env's convention.

``heightmap_from_cameras(colors, depths, intrinsics, extrinsics, bounds, pixel_size)``
back-projects every view's depth image, moves the points to the robot base frame, keeps
those inside ``bounds``, takes the highest point of each heightmap cell per view and
fuses the views: the height of a cell is the highest any view saw there, its colour the
mean colour of the views that saw that top (within ``color_tolerance``). The result is in
exactly the observation convention of ``etn.env`` (``etn.geometry``): ``depth[u, v]`` is the
height above the table (m) of the cell centred on x = x0 + (v + .5) ps, y = y0 + (u + .5) ps;
rows along +y, columns along +x.

Camera model (the usual one of RGB-D drivers and OpenCV):

* ``intrinsics``: K (3, 3) per view, pixels; pixel (row r, column c) has its centre at
  image coordinates (c, r), so a point (x, y, z) of the camera frame is seen at
  c = fx x / z + cx, r = fy y / z + cy;
* camera frame: x right, y down, z along the optical axis (forward);
* ``extrinsics``: T (4, 4) per view, camera frame -> robot base frame (metres), the base
  frame being the env's world frame (z up, table top at ``bounds[2, 0]``);
* ``depths``: (H, W) per view, metres along the optical axis (z, not the ray length);
  0, negative, NaN or inf mark pixels without a measurement;
* ``colors``: (H, W, 3) uint8 per view, registered to its depth image.

Cells no view saw are reported in ``seen`` (False); with ``fill=True`` they take the
height and colour of their nearest seen cell, so a policy gets a hole-free heightmap.
Nothing here needs a simulator: a robot's calibrated cameras are used the same way.
"""

from __future__ import annotations

import numpy as np

from etn import geometry

__all__ = ["points_from_depth", "heightmap_from_cameras", "view_heightmap"]

#: Views whose height at a cell is within this much (m) of the fused height give it colour.
COLOR_TOLERANCE = 0.005
#: Points down to this far (m) below the table still count (as height 0): depth noise and
#: calibration error scatter the table's points on both sides of it.
BELOW_TABLE = 0.01


def points_from_depth(depth: np.ndarray, intrinsics: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points (N, 3) of the valid pixels of ``depth`` (H, W), and their flat indices (N,)."""
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"a depth image must be (H, W), got shape {depth.shape}")
    k = _matrix(intrinsics, (3, 3), "intrinsics")
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    if not (fx > 0 and fy > 0):
        raise ValueError(f"intrinsics need positive focal lengths, got fx={fx}, fy={fy}")
    valid = np.isfinite(depth) & (depth > 0)
    index = np.flatnonzero(valid)
    rows, cols = np.divmod(index, depth.shape[1])
    z = depth.reshape(-1)[index]
    points = np.stack([(cols - cx) * z / fx, (rows - cy) * z / fy, z], axis=1)
    return points, index


def view_heightmap(color: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray, extrinsics: np.ndarray,
                   bounds: np.ndarray = geometry.BOUNDS,
                   pixel_size: float = geometry.PIXEL_SIZE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One view's heightmap: (height (H, W) float32, colour (H, W, 3) uint8, seen (H, W) bool).

    The highest point of the view inside ``bounds`` per cell (points down to ``BELOW_TABLE``
    under the table read 0); unseen cells have height 0, colour 0 and ``seen`` False. Shapes and frames as in the module docstring.
    """
    bounds = np.asarray(bounds, dtype=np.float64)
    h, w = geometry.heightmap_shape(bounds, pixel_size)
    color = np.asarray(color)
    if color.shape != np.shape(depth) + (3,) or color.dtype != np.uint8:
        raise ValueError(f"a colour image must be uint8 {np.shape(depth) + (3,)} (its depth image's size), "
                         f"got {color.dtype} {color.shape}")
    t = _matrix(extrinsics, (4, 4), "extrinsics")
    points, index = points_from_depth(depth, intrinsics)
    world = points @ t[:3, :3].T + t[:3, 3]
    (x0, _), (y0, _), (z0, z1) = bounds
    col = np.floor((world[:, 0] - x0) / pixel_size).astype(np.int64)
    row = np.floor((world[:, 1] - y0) / pixel_size).astype(np.int64)
    keep = (row >= 0) & (row < h) & (col >= 0) & (col < w) & (world[:, 2] >= z0 - BELOW_TABLE) & (world[:, 2] <= z1)
    cell, rgb = row[keep] * w + col[keep], color.reshape(-1, 3)[index[keep]]
    z = np.maximum(world[keep, 2] - z0, 0.0)
    height = np.zeros(h * w, dtype=np.float32)
    colour = np.zeros((h * w, 3), dtype=np.uint8)
    seen = np.zeros(h * w, dtype=bool)
    if len(cell):
        order = np.lexsort((z, cell))  # by cell, then height: the last of each cell is its top
        cell, z, rgb = cell[order], z[order], rgb[order]
        top = np.r_[cell[1:] != cell[:-1], True]
        height[cell[top]], colour[cell[top]], seen[cell[top]] = z[top], rgb[top], True
    return height.reshape(h, w), colour.reshape(h, w, 3), seen.reshape(h, w)


def heightmap_from_cameras(colors, depths, intrinsics, extrinsics, bounds: np.ndarray = geometry.BOUNDS,
                           pixel_size: float = geometry.PIXEL_SIZE, fill: bool = False,
                           color_tolerance: float = COLOR_TOLERANCE) -> dict[str, np.ndarray]:
    """Fuse RGB-D views into one heightmap (see the module docstring).

    Args:
        colors, depths, intrinsics, extrinsics: one entry per view (lists, or arrays whose
            first axis is the view: (V, H, W, 3), (V, H, W), (V, 3, 3), (V, 4, 4)).
        bounds: (3, 2) workspace [[x0, x1], [y0, y1], [z0, z1]] in the base frame (m).
        pixel_size: heightmap cell size (m).
        fill: give unseen cells the height and colour of their nearest seen cell.
    Returns:
        ``{"color": uint8 (H, W, 3), "depth": float32 (H, W) heights above z0 (m),
        "seen": bool (H, W)}`` with (H, W) = ``geometry.heightmap_shape(bounds, pixel_size)``;
        ``seen`` is the cells some view measured (before any filling).
    """
    views = [list(v) for v in (colors, depths, intrinsics, extrinsics)]  # first axis: the views
    n = len(views[0])
    if n == 0 or any(len(v) != n for v in views):
        raise ValueError("colors, depths, intrinsics and extrinsics need one entry per view, "
                         f"got {[len(v) for v in views]}")
    heights, colours, seens = zip(*(view_heightmap(c, d, k, t, bounds, pixel_size) for c, d, k, t in zip(*views)))
    heights, colours, seens = np.stack(heights), np.stack(colours).astype(np.float32), np.stack(seens)
    fused = np.where(seens, heights, -np.inf).max(axis=0)
    seen = seens.any(axis=0)
    fused = np.where(seen, fused, 0.0).astype(np.float32)
    agree = seens & (np.abs(heights - fused) <= color_tolerance)
    count = agree.sum(axis=0)
    colour = (colours * agree[..., None]).sum(axis=0) / np.maximum(count, 1)[..., None]
    colour = np.round(colour).astype(np.uint8)
    if fill and seen.any() and not seen.all():
        from scipy import ndimage

        _, (rows, cols) = ndimage.distance_transform_edt(~seen, return_indices=True)
        fused, colour = fused[rows, cols], colour[rows, cols]
    return {"color": colour, "depth": fused, "seen": seen}


def _matrix(value, shape: tuple[int, int], name: str) -> np.ndarray:
    m = np.asarray(value, dtype=np.float64)
    if m.shape != shape or not np.isfinite(m).all():
        raise ValueError(f"{name} must be a finite {shape[0]}x{shape[1]} matrix, got shape {m.shape}")
    return m
