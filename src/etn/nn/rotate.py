"""Image-frame rotations of feature maps about their centre, and the lifting operator R_n.

Convention: a positive angle rotates the content counter-clockwise *as displayed*
(row 0 at the top, column 0 at the left), so ``rotate(x, k * pi / 2)`` equals
``torch.rot90(x, k, dims=(-2, -1))`` for square maps (to float rounding; tested).
The rotation centre is the map's centre, ((H - 1) / 2, (W - 1) / 2) in pixel
indices: the centre pixel of an odd-sized map, a pixel corner of an even-sized
one. Values are bilinearly interpolated; samples from outside the map are 0.
The output keeps the input's shape (for non-square maps and 90 degrees this is
*not* ``rot90``, whose output is transposed in shape).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

__all__ = ["rotate", "lift"]


def _cos_sin(angles: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    a = angles.to(torch.float64)
    c, s = torch.cos(a), torch.sin(a)
    # Snap the exact values of multiples of pi/2 (cos(pi/2) is 6e-17 in float64)
    # so quarter turns sample exactly on pixel centres.
    c = torch.where(c.abs() < 1e-12, torch.zeros_like(c), c)
    s = torch.where(s.abs() < 1e-12, torch.zeros_like(s), s)
    c = torch.where((c.abs() - 1).abs() < 1e-12, c.sign(), c)
    s = torch.where((s.abs() - 1).abs() < 1e-12, s.sign(), s)
    return c, s


def _grid(angles: torch.Tensor, h: int, w: int, dtype: torch.dtype, device) -> torch.Tensor:
    """Sampling grid (N, h, w, 2) for ``F.grid_sample(align_corners=False)``.

    Output pixel (i, j) has displayed coordinates x = j - cx (right), y = cy - i (up).
    A counter-clockwise rotation by a moves content from p to R(a) p, so the output
    at p reads the input at R(-a) p.
    """
    c, s = _cos_sin(angles)
    c, s = c.to(device)[:, None, None], s.to(device)[:, None, None]
    cy, cx = (h - 1) / 2.0, (w - 1) / 2.0
    i = torch.arange(h, dtype=torch.float64, device=device)[None, :, None]
    j = torch.arange(w, dtype=torch.float64, device=device)[None, None, :]
    x, y = j - cx, cy - i
    xs = c * x + s * y  # R(-a) = [[c, s], [-s, c]]
    ys = -s * x + c * y
    col, row = xs + cx, cy - ys
    # normalised coordinates of pixel centres for align_corners=False
    gx = (2.0 * col + 1.0) / w - 1.0
    gy = (2.0 * row + 1.0) / h - 1.0
    return torch.stack((gx, gy), dim=-1).to(dtype)


def rotate(x: torch.Tensor, angle) -> torch.Tensor:
    """Rotate maps counter-clockwise (as displayed) about their centre.

    x: (B, C, H, W) float. angle: a float (radians, the same for the batch) or a
    (B,) tensor (one angle per sample). Returns (B, C, H, W); zeros where the source
    falls outside the map. Differentiable with respect to x.
    """
    if x.dim() != 4:
        raise ValueError(f"expected (B, C, H, W), got {tuple(x.shape)}")
    b, _, h, w = x.shape
    angles = torch.as_tensor(angle, dtype=torch.float64)
    if angles.dim() == 0:
        angles = angles.expand(b)
    if angles.shape != (b,):
        raise ValueError(f"angle must be a scalar or shape ({b},), got {tuple(angles.shape)}")
    grid = _grid(angles, h, w, x.dtype, x.device)
    out = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    quarter = _quarter_turns(angles)
    if h == w and bool((quarter >= 0).any()):
        # grid_sample's coordinate (un)normalisation rounds (~1e-6): substitute the
        # exact permutation for quarter turns.
        exact = torch.stack([torch.rot90(x, k, dims=(-2, -1)) for k in range(4)])  # (4, B, C, H, W)
        pick = exact[quarter.clamp(min=0).to(x.device), torch.arange(b, device=x.device)]
        out = torch.where((quarter >= 0).to(x.device)[:, None, None, None], pick, out)
    return out


def _quarter_turns(angles: torch.Tensor) -> torch.Tensor:
    """k in 0..3 where angle == k*pi/2 (mod 2*pi) to float32 precision, else -1; (N,) long."""
    q = angles.to(torch.float64) / (math.pi / 2)
    k = torch.round(q)
    return torch.where((q - k).abs() < 1e-6, k.long() % 4, torch.full_like(k, -1).long())


def lift(x: torch.Tensor, n: int) -> torch.Tensor:
    """The lifting operator R_n: all n rotations by 2*pi*i/n, i = 0..n-1.

    x: (B, C, H, W) -> (B, n, C, H, W) with out[:, i] = rotate(x, 2*pi*i/n).
    Only the rotations that no exact grid permutation gives are interpolated (one
    ``grid_sample`` over them, the sampling grids shared by the batch): for even n the second
    half is the first turned by 180 degrees, ``out[:, i + n/2] == out[:, i].flip(-2, -1)``
    bit for bit (any H, W; ``etn.nn.correlation`` relies on it), and for square maps with
    4 | n the rest of each quarter is a ``rot90`` of the first quarter.
    """
    if x.dim() != 4:
        raise ValueError(f"expected (B, C, H, W), got {tuple(x.shape)}")
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    b, c, h, w = x.shape
    turns = 4 if (h == w and n % 4 == 0) else 2 if n % 2 == 0 else 1  # exact turns of the grid
    m = n // turns  # interpolated rotations: 2*pi*i/n, i < m
    angles = torch.arange(m, dtype=torch.float64) * (2.0 * math.pi / n)
    grid = _grid(angles, h, w, x.dtype, x.device)  # (m, H, W, 2)
    # Fold the batch into channels so that one grid per rotation serves every sample.
    xs = x.reshape(1, b * c, h, w).expand(m, b * c, h, w)
    first = F.grid_sample(xs, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    first = torch.cat((x.reshape(1, b * c, h, w), first[1:]))  # angle 0 is x itself
    if turns == 4:
        out = torch.cat([first] + [torch.rot90(first, k, dims=(-2, -1)) for k in (1, 2, 3)])
    elif turns == 2:
        out = torch.cat((first, first.flip(-2, -1)))
    else:
        out = first
    return out.reshape(n, b, c, h, w).transpose(0, 1)
