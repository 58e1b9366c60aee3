"""Transporter Net (Zeng et al. 2021): the non-equivariant baseline, pick and place.

All models take normalised observations ``obs`` of shape (B, 4, H, W) (RGB-D, see
``etn.models.preprocess``) and return logits; softmax over everything but the
batch axis gives the action distribution.

* ``TransporterPick`` (suction): (B, 4, H, W) -> (B, H, W).
* ``TransporterPickRotated`` (parallel-jaw gripper, the paper's adaptation of
  Zeng et al. 2018): lifts the *input* over C_n by rotating the observation to
  ``n_angles`` gripper frames, runs one pick ResNet on every copy and
  counter-rotates the outputs: (B, 4, H, W) -> (B, n_angles, H, W). Channel ``j``
  is a grasp at image angle ``j * pi / n_angles`` (CCW as displayed), the same
  bins as ``etn.agents.actions.ActionCoder.pick_bin``.
* ``TransporterPlace``: key net phi on the padded observation, query net psi on
  the stack of rotated crops R_n(c) (the crop is rotated *before* psi; the
  equivariant model rotates psi's output instead), scored by cross-correlation:
  (B, 4, H, W), pick_uv (B, 2) -> (B, n_rotations, H, W). Channel ``k`` is the
  picked object turned by image angle ``+2 pi k / n_rotations``, as in
  ``EquivariantPlace``.

Symmetry (Proposition 1 of the paper): rotating the crop by ``g`` in C_n permutes
the place channels by ``-g``; rotating the scene does *not* rotate the place map
(phi is a plain CNN) - only the equivariant model has that second symmetry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.utils.checkpoint import checkpoint

from etn.nn.correlation import correlate
from etn.nn.resnet import HourglassResNet
from etn.nn.rotate import rotate


def _rotate_many(x: torch.Tensor, angles: Sequence[float]) -> torch.Tensor:
    """(N, C, H, W) and R angles -> (N, R, C, H, W), entry r = ``rotate(x, angles[r])``."""
    return torch.stack([rotate(x, float(a)) for a in angles], dim=1)


def _center_crop(x: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Central (h, w) window of the last two axes (top-left bias when the margin is odd)."""
    top = (x.shape[-2] - h) // 2
    left = (x.shape[-1] - w) // 2
    return x[..., top : top + h, left : left + w]


def square_side(h: int, w: int) -> int:
    """Smallest side S >= the diagonal of an (h, w) image such that an S x S canvas holds it
    centred with equal margins (S - h and S - w even whenever h and w have the same parity).

    Rotating that canvas about its centre by any angle keeps every pixel of the image.
    """
    s = math.ceil(math.hypot(h, w))
    if (s - h) % 2:
        s += 1
    return s


def _pad_to(x: torch.Tensor, side: int) -> torch.Tensor:
    """Zero-pad (..., h, w) to (..., side, side), image centred (extra pixel bottom/right)."""
    h, w = x.shape[-2:]
    top, left = (side - h) // 2, (side - w) // 2
    return F.pad(x, (left, side - w - left, top, side - h - top))


class TransporterPick(nn.Module):
    """Suction pick ("attention") net: (B, 4, H, W) -> logits (B, H, W)."""

    def __init__(self, widths: str | Sequence[int] = "default", in_channels: int = 4):
        super().__init__()
        self.net = HourglassResNet(in_channels, 1, widths)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, H, W)."""
        return self.net(obs)[:, 0]


class TransporterPickRotated(nn.Module):
    """Parallel-jaw pick: one ResNet applied to ``n_angles`` rotated copies of the input.

    (B, 4, H, W) -> logits (B, n_angles, H, W); channel j = grasp at image angle
    ``theta_j = j * pi / n_angles``. For channel j the padded observation is turned
    by ``-theta_j`` (so that the grasp is axis-aligned in the net's frame), the net
    scores it, and its output is turned back by ``+theta_j`` and cropped.

    The observation is first padded to a square canvas of side >= its diagonal
    (358 for 320 x 160, vs 480 in the authors' code) so no rotation cuts it.

    Memory: the rotated copies go through the net ``chunk_size`` at a time. When
    gradients are needed and ``checkpoint`` is set, each chunk is recomputed in the
    backward pass (torch.utils.checkpoint), so only one chunk's activations are
    alive at once (about +1 forward pass of compute); otherwise all n copies'
    activations are kept, like the authors' baseline (~1.25 GB per copy there).

    Bilateral symmetry: a grasp at theta and at theta + pi is the same grasp, but a
    plain CNN does not know it. With ``bilateral=True`` channel j averages the
    scores of the copies turned by theta_j and theta_j + pi (2x compute); then a
    90-degree rotation of the input is, exactly, a cyclic shift of the channels by
    n/2 (mod n). Without it the shift holds for channels j < n/2 -> j + n/2 only,
    the wrapped half differs by the net's (lack of) 180-degree invariance.
    """

    def __init__(
        self,
        widths: str | Sequence[int] = "default",
        n_angles: int = 18,
        in_channels: int = 4,
        chunk_size: int | None = 6,
        checkpoint: bool = True,
        bilateral: bool = False,
    ):
        super().__init__()
        if n_angles < 1:
            raise ValueError("n_angles must be >= 1")
        self.net = HourglassResNet(in_channels, 1, widths)
        self.n_angles = n_angles
        self.chunk_size = chunk_size
        self.checkpoint = checkpoint
        self.bilateral = bilateral

    def angles(self) -> list[float]:
        """Image angles (radians) of the output channels, ``j * pi / n_angles``."""
        return [j * math.pi / self.n_angles for j in range(self.n_angles)]

    def _score(self, canvas: torch.Tensor, angles: list[float], h: int, w: int) -> torch.Tensor:
        """canvas (B, C, S, S) and r angles -> (B, r, h, w) scores of grasps at those angles."""
        b = canvas.shape[0]
        turned = _rotate_many(canvas, [-a for a in angles])  # (B, r, C, S, S)
        y = self.net(turned.flatten(0, 1))  # (B*r, 1, S, S)
        y = y.view(b, len(angles), *y.shape[-2:])
        back = torch.stack([rotate(y[:, i : i + 1], a)[:, 0] for i, a in enumerate(angles)], dim=1)
        return _center_crop(back, h, w)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, n_angles, H, W)."""
        h, w = obs.shape[-2:]
        canvas = _pad_to(obs, square_side(h, w))
        angles = self.angles()
        if self.bilateral:
            angles = angles + [a + math.pi for a in angles]
        step = self.chunk_size or len(angles)
        recompute = self.checkpoint and torch.is_grad_enabled() and step < len(angles)
        parts = []
        for start in range(0, len(angles), step):
            chunk = angles[start : start + step]
            if recompute:
                parts.append(checkpoint(self._score, canvas, chunk, h, w, use_reentrant=False))
            else:
                parts.append(self._score(canvas, chunk, h, w))
        out = torch.cat(parts, dim=1)
        if self.bilateral:
            out = out.view(out.shape[0], 2, self.n_angles, h, w).mean(dim=1)
        return out


class TransporterPlace(nn.Module):
    """Transporter place ("transport") net: (B, 4, H, W), pick_uv (B, 2) -> logits (B, n_rotations, H, W).

    logits = scale * correlate(phi(pad(obs)), psi(R_n(c)))[..., :H, :W], where

    * ``pad`` zero-pads by ``crop_size // 2`` on every side, so phi's map is
      (B, feature_dim, H + crop, W + crop);
    * ``c`` is the crop of side ``crop_size`` whose pixel ``crop_size // 2`` is the
      pick pixel (rows ``u - crop/2 .. u + crop/2 - 1``), so that a scene patch
      equal to the crop at cell q scores highest at output cell q;
    * ``R_n(c)[k]`` is the crop turned by ``+2 pi k / n`` about its centre; the crop
      is cut with a margin (side ``context_size``, covering the crop's corners at
      any angle), rotated, then centre-cropped, so the corners of a rotated crop
      hold real scene rather than zeros (like Ravens, which rotates the scene about
      the pick point);
    * psi is applied to each of the n rotated crops independently, giving kernels
      (B, n, feature_dim, crop, crop).

    ``scale = 1 / (feature_dim * crop_size**2)`` makes a logit the *mean* of the
    products phi . psi rather than their sum (12,288 terms for 3 x 64 x 64), so
    initial logits are O(1e-4) and the initial loss is ln(n * H * W) (14.4 at
    320 x 160) instead of saturated, while the nets can still scale their outputs.
    """

    def __init__(
        self,
        widths: str | Sequence[int] = "default",
        n_rotations: int = 36,
        crop_size: int = 64,
        feature_dim: int = 3,
        in_channels: int = 4,
        head_std: float = 0.1,
    ):
        super().__init__()
        if crop_size < 2 or crop_size % 2:
            raise ValueError("crop_size must be even (the crop is centred between pixels)")
        self.n_rotations = n_rotations
        self.crop_size = crop_size
        self.feature_dim = feature_dim
        # Half-diagonal of the crop, rounded up, keeping the margin symmetric.
        margin = math.ceil(crop_size * (math.sqrt(2.0) - 1.0) / 2.0)
        self.context_size = crop_size + 2 * margin
        self.key = HourglassResNet(in_channels, feature_dim, widths, head_std=head_std)  # phi
        self.query = HourglassResNet(in_channels, feature_dim, widths, head_std=head_std)  # psi
        self.scale = 1.0 / (feature_dim * crop_size * crop_size)

    def angles(self) -> list[float]:
        """Image angles (radians) of the output channels, ``2 pi k / n_rotations``."""
        return [2.0 * math.pi * k / self.n_rotations for k in range(self.n_rotations)]

    def crop(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W), pick_uv (B, 2) integer (row, col) -> context crops (B, C, S, S), S = context_size.

        The crop's centre (S/2 - 1/2 in crop pixels) lies half a pixel above-left of
        the pick pixel, which sits at crop index S // 2.
        """
        half = self.context_size // 2
        padded = F.pad(obs, (half, half, half, half))
        uv = pick_uv.to(torch.long).tolist()
        # Padded row u + half - half = u is the crop's first row: rows u - half .. u + half - 1.
        return torch.stack(
            [padded[i, :, u : u + self.context_size, v : v + self.context_size] for i, (u, v) in enumerate(uv)]
        )

    def kernels(self, context: torch.Tensor) -> torch.Tensor:
        """Context crops (B, C, S, S) -> psi(R_n(c)) (B, n_rotations, feature_dim, crop, crop)."""
        b = context.shape[0]
        lifted = _center_crop(_rotate_many(context, self.angles()), self.crop_size, self.crop_size)
        k = self.query(lifted.flatten(0, 1))  # (B*n, feature_dim, crop, crop)
        return k.view(b, self.n_rotations, self.feature_dim, self.crop_size, self.crop_size)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> phi(pad(obs)) (B, feature_dim, H + crop, W + crop)."""
        p = self.crop_size // 2
        return self.key(F.pad(obs, (p, p, p, p)))

    def forward_crop(self, obs: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """obs (B, C, H, W), context crops (B, C, S, S) -> logits (B, n_rotations, H, W)."""
        h, w = obs.shape[-2:]
        out = correlate(self.features(obs), self.kernels(context))  # (B, n, H + 1, W + 1)
        return out[..., :h, :w] * self.scale

    def forward(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """obs (B, C, H, W), pick_uv (B, 2) -> logits (B, n_rotations, H, W)."""
        return self.forward_crop(obs, self.crop(obs, pick_uv))
