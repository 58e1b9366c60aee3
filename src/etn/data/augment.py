"""Random SE(2) augmentation applied consistently to an observation and its actions.

As in Transporter Net: the heightmap is rotated about a random pivot and shifted,
and the pick and place poses are carried along, so the sample stays a valid
demonstration. Transforms that would push the pick or place pixel out of the
image are rejected and re-drawn.

Frames: images are (C, H, W) with rows along world y and columns along world x
(see ``etn.geometry``). A rotation by ``phi`` counter-clockwise *as displayed*
(``torch.rot90`` sense) is a world rotation by ``-phi``; world yaws therefore
change by ``-phi``.

The same transform moves world points (``SE2Transform.apply_to_world``: the rigid motion of
the table that the image warp shows) and the ground-truth state (``transform_state``: every
present object's position and yaw; sizes and the ``present`` column unchanged), so a GT-state
sample stays consistent with its actions and with its warped images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class SE2Transform:
    """Pixel transform p' = R(phi) (p - pivot) + pivot + shift, p = (row, col) of cell centres.

    ``phi`` is the image-frame angle (CCW as displayed). ``world_yaw`` is the
    matching change of every world yaw.
    """

    phi: float
    pivot: tuple[float, float]
    shift: tuple[float, float]

    @property
    def world_yaw(self) -> float:
        return -self.phi

    def _matrix(self) -> np.ndarray:
        # In (row, col) coordinates with rows pointing down, a CCW-as-displayed
        # rotation by phi maps (row, col) -> (r cos + ... ). Derive from the
        # (x=col, y=-row) frame where displayed CCW is the usual rotation.
        c, s = math.cos(self.phi), math.sin(self.phi)
        # (x, y) = (col, -row); rotate; back to (row, col).
        return np.array([[c, -s], [s, c]])  # acts on (x, y)

    def apply_to_pixel(self, uv) -> tuple[float, float]:
        """Transform a (row, col) pixel position (cell indices, centre at +0.5)."""
        r = float(uv[0]) + 0.5 - self.pivot[0]
        c = float(uv[1]) + 0.5 - self.pivot[1]
        x, y = c, -r
        m = self._matrix()
        x2, y2 = m @ np.array([x, y])
        r2, c2 = -y2 + self.pivot[0] + self.shift[0], x2 + self.pivot[1] + self.shift[1]
        return r2 - 0.5, c2 - 0.5

    def apply_to_world(self, xy, bounds, pixel_size: float) -> tuple[float, float]:
        """Transform a world (x, y) point (m) on the grid of ``bounds`` / ``pixel_size``: the point
        that lands where the warped image shows it (continuous, not snapped to a cell)."""
        x0, y0 = float(bounds[0][0]), float(bounds[1][0])
        u = (float(xy[1]) - y0) / pixel_size - 0.5  # continuous cell index (centre at +0.5)
        v = (float(xy[0]) - x0) / pixel_size - 0.5
        u2, v2 = self.apply_to_pixel((u, v))
        return x0 + (v2 + 0.5) * pixel_size, y0 + (u2 + 0.5) * pixel_size

    def warp(self, image: torch.Tensor, mode: str = "nearest", fill=None) -> torch.Tensor:
        """Warp a (C, H, W) or (B, C, H, W) image; cells from outside the image become ``fill``.

        ``fill``: None (0 in every channel) or C values, one per channel (e.g. the colour and
        height of the empty table, so that a turned scene shows table where the view ends).
        """
        squeeze = image.dim() == 3
        x = image.unsqueeze(0) if squeeze else image
        if fill is not None:
            fill = torch.as_tensor(fill, dtype=x.dtype, device=x.device).reshape(1, -1, 1, 1)
            if fill.shape[1] != x.shape[1]:
                raise ValueError(f"fill has {fill.shape[1]} values for {x.shape[1]} channels")
            out = self.warp(x - fill, mode) + fill
            return out[0] if squeeze else out
        _, _, h, w = x.shape
        # Output cell (r', c') samples input at the inverse transform.
        rows = torch.arange(h, dtype=torch.float64) + 0.5
        cols = torch.arange(w, dtype=torch.float64) + 0.5
        rr, cc = torch.meshgrid(rows, cols, indexing="ij")
        r = rr - self.pivot[0] - self.shift[0]
        c = cc - self.pivot[1] - self.shift[1]
        xx, yy = c, -r
        cs, sn = math.cos(self.phi), math.sin(self.phi)
        # inverse rotation
        xi = cs * xx + sn * yy
        yi = -sn * xx + cs * yy
        src_r = -yi + self.pivot[0]
        src_c = xi + self.pivot[1]
        # grid_sample wants (x=col, y=row) in [-1, 1] with align_corners=False.
        grid = torch.stack((src_c / w * 2 - 1, src_r / h * 2 - 1), dim=-1).to(x.dtype)
        grid = grid.unsqueeze(0).expand(x.shape[0], h, w, 2)
        out = F.grid_sample(x, grid, mode=mode, padding_mode="zeros", align_corners=False)
        return out[0] if squeeze else out


def background_fill(color: torch.Tensor) -> list[float]:
    """What a turned heightmap shows where the camera's view ends: the empty table.

    color: uint8 (H, W, 3) -> [r, g, b, 0.0], the per-channel median colour of the image (the
    table, which covers most of a tabletop heightmap) and height 0 (the table's surface). With
    zeros instead (black), the corners of nearly every turned training image are black while no
    test image has any, and a one-demo pick network learned to put its mass on the corner pixel
    of unturned test images.
    """
    flat = color.reshape(-1, color.shape[-1]).float()
    return [*flat.median(dim=0).values.tolist(), 0.0]


def random_transform(
    shape: tuple[int, int],
    pixels: list[tuple[float, float]],
    rng: np.random.Generator,
    max_shift: float | None = None,
    tries: int = 100,
) -> SE2Transform:
    """Draw a random rotation (uniform in [0, 2 pi)) and shift that keeps ``pixels`` inside.

    The pivot is the first pixel (the pick), so the picked object stays in
    view. Falls back to the identity if no draw keeps every pixel inside.
    """
    h, w = shape
    max_shift = max_shift if max_shift is not None else 0.25 * min(h, w)
    pivot = (float(pixels[0][0]) + 0.5, float(pixels[0][1]) + 0.5)
    margin = 1.0
    for _ in range(tries):
        t = SE2Transform(
            phi=float(rng.uniform(0.0, 2.0 * math.pi)),
            pivot=pivot,
            shift=(float(rng.uniform(-max_shift, max_shift)), float(rng.uniform(-max_shift, max_shift))),
        )
        ok = True
        for p in pixels:
            r, c = t.apply_to_pixel(p)
            if not (margin <= r < h - 1 - margin and margin <= c < w - 1 - margin):
                ok = False
                break
        if ok:
            return t
    return SE2Transform(phi=0.0, pivot=pivot, shift=(0.0, 0.0))


def transform_state(state: np.ndarray, t: SE2Transform, bounds, pixel_size: float) -> np.ndarray:
    """The ground-truth state (``etn.state``, (S, 8)) after the table moved by ``t``: each present
    row's (x, y) by ``t.apply_to_world`` and its yaw by ``t.world_yaw``; absent rows stay zero."""
    from etn import state as gt

    out = np.array(state, dtype=np.float32, copy=True)
    c, s = math.cos(t.world_yaw), math.sin(t.world_yaw)
    for row in out:
        if row[gt.PRESENT] != 1:
            continue
        row[gt.X], row[gt.Y] = t.apply_to_world((row[gt.X], row[gt.Y]), bounds, pixel_size)
        cos_yaw, sin_yaw = float(row[gt.COS]), float(row[gt.SIN])
        row[gt.COS], row[gt.SIN] = c * cos_yaw - s * sin_yaw, s * cos_yaw + c * sin_yaw
    return out
