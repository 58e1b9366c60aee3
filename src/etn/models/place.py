"""Equivariant place model: logits = R_n(psi(c)) * pad(phi(o)) (cross-correlation; or phi(pad(o)))."""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from etn.models.config import ModelConfig
from etn.models.preprocess import crop_around
from etn.nn.correlation import correlate, correlate_bordered
from etn.nn.rotate import lift
from etn.nn.unet import EquivariantUNet

__all__ = ["EquivariantPlace"]


class EquivariantPlace(nn.Module):
    """Pick-conditioned place logits, C_n x C_n-equivariant (the paper's Proposition 2).

    forward(obs (B, C, H, W), pick_uv (B, 2) long (row, col)) -> logits (B, R, H, W), C = config.in_channels,
    R = n_rotations. logits[b, k, u, v] scores placing the picked object's crop centre at
    pixel (u, v) with the object rotated by image angle +2*pi*k/R (counter-clockwise as
    displayed). Softmax over all R*H*W entries is left to the loss.

    Computation (r = crop_size / 2, S = 2r + 1):
      c   = crop_around(obs, pick_uv, r)             (B, C, S, S), centred on the pick pixel
      pad(phi(obs), r)                               (B, k, H+2r, W+2r), zeros past the scene; with
                                                     config.place_border "input": phi(pad(obs, r))
      Psi = lift(disk * psi(c), R)                   (B, R, k, S, S), rotations +2*pi*i/R
      logits = correlate(phi, Psi) / sqrt(k * S^2)   (B, R, H, W) -- valid correlation of a
               (H+2r)-map with an S-kernel has exactly H rows, kernel centre over pixel u;
               for an even R, Psi's second half is its first turned by 180 degrees, and the
               correlation transforms only the first (``half_turns``).
    The 1/sqrt(k*S^2) scale (k*S^2 = 12,675 summed products by default; as in scaled
    dot-product attention, and as ``TransporterPlace``) sets the softmax temperature. The
    initial logits are not uniform (std ~30, initial loss ~100-150 against ln(36*H*W) = 14.4),
    and that is what makes the place learn in a few steps: with a sharp softmax the loss
    pushes down the competing peaks (the neighbouring rotations, look-alike places), with a
    flat one it only lifts the target against the mean. Measured on block-insertion, 1 demo,
    lite, lr 1e-4, success at step 20 (docs/CONVERGENCE.md): 1/(k*S^2) 0%, no scale (initial
    loss ~15,000) 55%, 1/sqrt(k*S^2) 90%.

    Symmetry (tested): with T_g = rot90 and shifts m1, m2 = R * g1 / (2 pi), R * g2 / (2 pi),
      place_logits_from_crop(T_g2 o, T_g1 c) = roll(T_g2 place_logits_from_crop(o, c), m2 - m1, dim=1).
    Batches are processed jointly (grouped FFT correlation, no loop over samples).
    """

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = config or ModelConfig()
        c = self.config
        self.radius = c.crop_size // 2
        self.n_rotations = c.n_rotations
        # lift's kernels r + R/2 are kernels r turned by 180 degrees (exactly), which the
        # correlation turns into half the kernel FFTs (etn.nn.correlation)
        self.half_turns = c.n_rotations % 2 == 0
        self.phi = EquivariantUNet(c.group_order, c.in_channels, c.place_channels, c.unet_widths, c.kernel_size,
                                   c.padding, c.unet_head_input)
        self.psi = EquivariantUNet(c.group_order, c.in_channels, c.place_channels, c.unet_widths, c.kernel_size,
                                   c.padding, c.unet_head_input)
        side = 2 * self.radius + 1
        self.scale = 1.0 / math.sqrt(c.place_channels * side * side)
        # Psi's support must not depend on the rotation: rotating a square kernel cuts its
        # corners at some angles and not at others, and the net then learns the demo's
        # angle only modulo 90 degrees from that artefact. A disk is the same at every angle.
        yy, xx = torch.meshgrid(torch.arange(side) - self.radius, torch.arange(side) - self.radius, indexing="ij")
        self.register_buffer("disk", ((yy**2 + xx**2) <= self.radius**2).float()[None, None], persistent=False)

    def crop(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """The place crop c, (B, C, crop_size + 1, crop_size + 1), centred on the pick pixel."""
        return crop_around(obs, pick_uv, self.radius)

    def kernels(self, crop: torch.Tensor) -> torch.Tensor:
        """Psi(c) = R_n(disk * psi(c)): (B, C, S, S) -> (B, R, k, S, S)."""
        return lift(self.psi(crop) * self.disk, self.n_rotations)

    def scene_features(self, obs: torch.Tensor) -> torch.Tensor:
        """phi(pad(o)) or pad(phi(o)) (``ModelConfig.place_border``): (B, C, H, W) -> (B, k, H + 2r, W + 2r).
        Both pads are zeros and commute with rot90, so either keeps phi's equivariance."""
        r = self.radius
        if self.config.place_border == "features":
            return F.pad(self.phi(obs), (r, r, r, r))
        return self.phi(F.pad(obs, (r, r, r, r)))

    def place_logits_from_crop(self, obs: torch.Tensor, crop: torch.Tensor) -> torch.Tensor:
        """Place logits for an explicit crop: obs (B, C, H, W), crop (B, C, S, S) -> (B, R, H, W)."""
        side = 2 * self.radius + 1
        if crop.shape[-2:] != (side, side):
            raise ValueError(f"crop must be {side}x{side} (crop_size + 1), got {tuple(crop.shape[-2:])}")
        if crop.shape[0] != obs.shape[0]:
            raise ValueError("obs and crop batch sizes differ")
        kernels = self.kernels(crop)
        if self.config.place_border == "features":
            # = correlate(self.scene_features(obs), kernels): the frame of zeros is known, so
            # the FFTs are 360x192 instead of 384x224 for a 320x160 scene (etn.nn.correlation).
            return correlate_bordered(self.phi(obs), kernels, self.radius, self.half_turns) * self.scale
        return correlate(self.scene_features(obs), kernels, self.half_turns) * self.scale

    def forward(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        return self.place_logits_from_crop(obs, self.crop(obs, pick_uv))

