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
  picked object turned by image angle ``+2 pi k / n_rotations``; crop (odd,
  ``crop_size + 1`` pixels, centred on the pick pixel), padding and scaling are
  those of ``EquivariantPlace``, so either place model can follow either pick model.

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

from etn.models.preprocess import crop_around
from etn.nn.correlation import correlate
from etn.nn.resnet import HourglassResNet
from etn.nn.rotate import lift, rotate

#: Pick head init gain (weight std = gain / sqrt(width)): initial pick logits have a std of
#: ~0.03-0.1, so the loss starts at ~ln(H W). In a 25-step single-sample check (lite, lr 1e-4)
#: head stds of 0.01 / 0.1 / 1.0 took the loss from 10.8 to 10.1 / 6.1 / 3.8.
PICK_HEAD_GAIN = 2.0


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
        self.net = HourglassResNet(in_channels, 1, widths, head_gain=PICK_HEAD_GAIN)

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

    Memory: the B * n rotated copies go through the net in chunks of about
    ``chunk_size`` images (whole angles per chunk, at least one). When gradients are
    needed and ``checkpoint`` is set, each chunk is recomputed in the backward pass
    (torch.utils.checkpoint), so only one chunk's activations are alive at once,
    for about one extra forward pass of compute; otherwise all copies' activations
    are kept, like the authors' baseline (~1.25 GB per copy at 480 x 480 there).
    ``chunk_size=None`` runs all copies in one batch.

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
        chunk_size: int | None = 8,
        checkpoint: bool = True,
        bilateral: bool = False,
    ):
        super().__init__()
        if n_angles < 1:
            raise ValueError("n_angles must be >= 1")
        self.net = HourglassResNet(in_channels, 1, widths, head_gain=PICK_HEAD_GAIN)
        self.n_angles = n_angles
        self.chunk_size = chunk_size
        self.checkpoint = checkpoint
        self.bilateral = bilateral

    def angles(self) -> list[float]:
        """Image angles (radians) of the output channels, ``j * pi / n_angles``."""
        return [j * math.pi / self.n_angles for j in range(self.n_angles)]

    def _score(self, canvas: torch.Tensor, angles: list[float], h: int, w: int) -> torch.Tensor:
        """canvas (B, C, S, S) and r angles -> (B, r, h, w) scores of grasps at those angles."""
        b, c, s, _ = canvas.shape
        r = len(angles)
        # One batch of B*r copies, copy (b, i) turned by -angles[i]; rotate() snaps quarter turns to rot90.
        theta = torch.tensor(angles, dtype=torch.float64).repeat(b)  # (B*r,)
        copies = canvas[:, None].expand(b, r, c, s, s).reshape(b * r, c, s, s)
        y = self.net(rotate(copies, -theta))  # (B*r, 1, S, S)
        back = rotate(y, theta).view(b, r, s, s)
        return _center_crop(back, h, w)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, n_angles, H, W)."""
        h, w = obs.shape[-2:]
        canvas = _pad_to(obs, square_side(h, w))
        angles = self.angles()
        if self.bilateral:
            angles = angles + [a + math.pi for a in angles]
        b = obs.shape[0]
        step = len(angles) if self.chunk_size is None else max(1, self.chunk_size // b)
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


def _crop_geometry(crop_size: int, feature_dim: int) -> tuple[int, int, float]:
    """(radius r, context radius, logit scale) of a place net with ``crop_size`` (even) crops:
    S = 2r + 1 pixels; the context (cut before rotating) reaches ceil(r sqrt 2) + 1; the
    correlation of feature_dim x S x S products is scaled by 1 / sqrt(feature_dim S^2)."""
    if crop_size < 2 or crop_size % 2:
        raise ValueError("crop_size must be even (the crop has crop_size + 1 pixels per side)")
    r = crop_size // 2
    return r, math.ceil(r * math.sqrt(2.0)) + 1, 1.0 / math.sqrt(feature_dim * (2 * r + 1) ** 2)


class TransporterPlace(nn.Module):
    """Transporter place ("transport") net: (B, 4, H, W), pick_uv (B, 2) -> logits (B, n_rotations, H, W).

    logits = scale * correlate(phi(pad(obs)), psi(R_n(c))), where (r = crop_size / 2,
    S = 2r + 1, the crop convention of ``etn.models.preprocess.crop_around`` shared
    with ``EquivariantPlace``):

    * ``pad`` zero-pads by r on every side: phi's map is (B, feature_dim, H + 2r, W + 2r)
      and the valid correlation with S x S kernels has exactly H x W cells, the
      kernel's centre over cell (u, v);
    * ``c`` is the S x S crop centred on the pick pixel;
    * ``R_n(c)[k]`` is c turned by ``+2 pi k / n`` about its centre pixel. The crop is
      cut with a margin (radius ``context_radius`` = ceil(r sqrt 2) + 1, enough for
      bilinear samples at the rotated corners), lifted, then centre-cropped to S, so
      the corners of a rotated crop hold real scene rather than zeros (as in Ravens,
      which rotates the scene about the pick point). Rotating that context by 90
      degrees is still exactly a quarter-turn of every R_n(c)[k];
    * psi runs on each of the n rotated crops independently (one batch of B * n),
      giving kernels (B, n, feature_dim, S, S). This rotate-then-encode order is
      what makes the baseline n times costlier in psi than ``EquivariantPlace``
      (encode once, rotate psi's output).

    ``scale = 1 / sqrt(feature_dim * S**2)`` (as in scaled dot-product attention)
    keeps the sum of 12,675 products (3 x 65 x 65) from saturating the softmax: with
    ``head_gain = 0.5`` the initial logits have a std of ~0.03 and the initial loss is
    ~ln(n H W) (14.4 at 320 x 160; the authors' code starts near 10^3). A 1/N (mean)
    scale also starts at ln(n H W) but, in a 25-step single-sample check, learned
    several times slower: the logits' gradient shrinks with it.
    """

    def __init__(
        self,
        widths: str | Sequence[int] = "default",
        n_rotations: int = 36,
        crop_size: int = 64,
        feature_dim: int = 3,
        in_channels: int = 4,
        head_gain: float = 0.5,
    ):
        super().__init__()
        self.radius, self.context_radius, self.scale = _crop_geometry(crop_size, feature_dim)
        self.n_rotations = n_rotations
        self.crop_size = crop_size
        self.feature_dim = feature_dim
        self.key = HourglassResNet(in_channels, feature_dim, widths, head_gain=head_gain)  # phi
        self.query = HourglassResNet(in_channels, feature_dim, widths, head_gain=head_gain)  # psi

    def crop(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W), pick_uv (B, 2) long (row, col) -> context crops (B, C, Sc, Sc),
        Sc = 2 * context_radius + 1, centred on the pick pixel, zero outside the scene."""
        return crop_around(obs, pick_uv, self.context_radius)

    def kernels(self, context: torch.Tensor) -> torch.Tensor:
        """Context crops (B, C, Sc, Sc) -> psi(R_n(c)) (B, n_rotations, feature_dim, S, S)."""
        b = context.shape[0]
        side = 2 * self.radius + 1
        lifted = _center_crop(lift(context, self.n_rotations), side, side)  # (B, n, C, S, S)
        k = self.query(lifted.flatten(0, 1))  # (B*n, feature_dim, S, S)
        return k.view(b, self.n_rotations, self.feature_dim, side, side)

    def scene_features(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> phi(pad(obs)) (B, feature_dim, H + 2r, W + 2r)."""
        r = self.radius
        return self.key(F.pad(obs, (r, r, r, r)))

    def place_logits_from_crop(self, obs: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """obs (B, C, H, W), context crops (B, C, Sc, Sc) (see ``crop``) -> logits (B, n_rotations, H, W)."""
        sc = 2 * self.context_radius + 1
        if context.shape[-2:] != (sc, sc) or context.shape[0] != obs.shape[0]:
            raise ValueError(f"context must be (B={obs.shape[0]}, C, {sc}, {sc}), got {tuple(context.shape)}")
        return correlate(self.scene_features(obs), self.kernels(context)) * self.scale

    def forward(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """obs (B, C, H, W), pick_uv (B, 2) -> logits (B, n_rotations, H, W)."""
        return self.place_logits_from_crop(obs, self.crop(obs, pick_uv))


class TransporterGoalSplitPlace(nn.Module):
    """Transporter-Goal-Split place net (Seita et al. 2021): the goal image gates both feature maps.

    forward(obs (B, 8, H, W) = o_t || o_g (scene RGB-D, then goal RGB-D), pick_uv (B, 2))
    -> logits (B, n_rotations, H, W), channel k = the picked object turned by image angle
    +2 pi k / n_rotations (the convention of ``TransporterPlace``).

    With P = pad by r = crop_size / 2 (so the valid correlation has H x W cells):
      g       = phi_goal(P(o_g))                     (B, k, H + 2r, W + 2r)
      f_key   = phi_key(P(o_t)) * g,  f_query = phi_query(P(o_t)) * g   (Hadamard products)
      logits  = scale * R_n(f_query[a_pick]) * f_key (cross-correlation),
    f_query[a_pick] being the S x S crop of f_query centred on the pick (S = crop_size + 1),
    rotated n times about its centre (cut with a margin, as ``TransporterPlace`` does with
    the image crop) - the features are rotated, not the image. ``scale`` as in ``TransporterPlace``.

    The gate starts open: phi_goal's head bias is initialised to ``goal_bias`` = 1, so at
    initialisation g = 1 + (a small goal-dependent term) and the net starts as the plain
    Transporter place, its logits as spread as ``TransporterPlace``'s (std ~0.02 on a
    goal-four-blocks scene, lite). With the zero bias of the other heads the logits are a
    product of three small outputs (std ~1e-6: a flat saddle), and in 1000 steps the place
    loss mostly stayed at ln(36 H W) (goal-four-blocks, goal-cable-align). The equations are
    unchanged; only where training starts.
    """

    def __init__(
        self,
        widths: str | Sequence[int] = "default",
        n_rotations: int = 36,
        crop_size: int = 64,
        feature_dim: int = 3,
        scene_channels: int = 4,
        goal_bias: float = 1.0,
        head_gain: float = 0.5,
    ):
        super().__init__()
        self.radius, self.context_radius, self.scale = _crop_geometry(crop_size, feature_dim)
        self.n_rotations, self.crop_size = n_rotations, crop_size
        self.feature_dim, self.scene_channels = feature_dim, scene_channels
        self.key = HourglassResNet(scene_channels, feature_dim, widths, head_gain=head_gain)  # phi_key
        self.query = HourglassResNet(scene_channels, feature_dim, widths, head_gain=head_gain)  # phi_query
        self.goal = HourglassResNet(scene_channels, feature_dim, widths, head_gain=head_gain)  # phi_goal
        nn.init.constant_(self.goal.head.bias, goal_bias)  # the gate starts open (class docstring)

    def forward(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        c = self.scene_channels
        if obs.dim() != 4 or obs.shape[1] != 2 * c:
            raise ValueError(f"expected o_t || o_g, (B, {2 * c}, H, W), got {tuple(obs.shape)}")
        r = self.radius
        scene, goal = F.pad(obs[:, :c], (r, r, r, r)), F.pad(obs[:, c:], (r, r, r, r))
        g = self.goal(goal)
        f_key, f_query = self.key(scene) * g, self.query(scene) * g
        context = crop_around(f_query, pick_uv + r, self.context_radius)  # pick in padded coordinates
        side = 2 * r + 1
        kernels = _center_crop(lift(context, self.n_rotations), side, side)  # (B, n, k, S, S)
        return correlate(f_key, kernels) * self.scale
