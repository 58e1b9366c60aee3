"""Equivariant pick-angle model f_theta on quotient C_{2m}/C_2 fields (m = n_pick_angles)."""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from etn.models.config import ModelConfig
from etn.models.preprocess import crop_around
from etn.nn.equivariant import QUOTIENT, TRIVIAL, EquivariantConv, ResidualBlock, max_pool
from etn.precision import float32_head

__all__ = ["EquivariantPickAngle"]


class EquivariantPickAngle(nn.Module):
    """f_theta: gripper-angle logits at a pick pixel.

    forward(obs (B, C, H, W), pick_uv (B, 2) long (row, col)) -> logits (B, m), m = n_pick_angles.
    Bin j is the gripper angle j * pi / m in the image frame, counter-clockwise as
    displayed (angles pi apart are the same grasp: bilateral symmetry). Softmax over
    the m bins is left to the loss.

    Input: the crop of radius angle_crop_size / 2 centred on the pick pixel
    (``crop_around``: odd, (s+1) x (s+1), zero outside the scene).
    Network (group C_{2m}, all hidden fields quotient C_{2m}/C_2, m channels each):
    lift trivial -> a0 fields (k=5), then [max-pool, residual block] x 3
    (a0 -> a0, a0 -> a1, a1 -> a2), max-pool, conv a2 -> a2, conv a2 -> 1 field,
    global average pool -> m logits.
    Equivariance: rotating the scene and the pick pixel by 2*pi*t/(2m) rolls the logits
    by +t (exact on the pixel grid for 90 degrees, t = m/2; 180 degrees: invariant).
    """

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = config or ModelConfig()
        c = self.config
        self.m = c.n_pick_angles
        n = 2 * self.m
        a0, a1, a2 = c.angle_widths
        k = c.kernel_size
        self.radius = c.angle_crop_size // 2
        pad = c.padding
        self.lift = EquivariantConv(n, TRIVIAL, c.in_channels, QUOTIENT, a0, c.angle_lift_kernel, padding=pad)
        self.blocks = nn.ModuleList(
            [ResidualBlock(n, a, b, QUOTIENT, k, pad) for a, b in ((a0, a0), (a0, a1), (a1, a2))]
        )
        self.conv = EquivariantConv(n, QUOTIENT, a2, QUOTIENT, a2, k, padding=pad)
        self.head = EquivariantConv(n, QUOTIENT, a2, QUOTIENT, 1, k, padding=pad)

    def forward_crop(self, crop: torch.Tensor) -> torch.Tensor:
        """crop (B, C, S, S), S odd (centred on the pick pixel) -> logits (B, m)."""
        if crop.dim() != 4 or crop.shape[-1] != crop.shape[-2] or crop.shape[-1] % 2 == 0:
            raise ValueError(f"expected square odd crops (B, C, S, S), got {tuple(crop.shape)}")
        h = F.relu(self.lift(crop))
        for block in self.blocks:
            h = block(max_pool(h))
        h = F.relu(self.conv(max_pool(h)))
        return float32_head(self.head, h).mean(dim=(-2, -1))  # float32 logits under bf16 (etn.precision)

    def forward(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        return self.forward_crop(crop_around(obs, pick_uv, self.radius))

    def bin_angles(self) -> torch.Tensor:
        """(m,) image-frame gripper angle of each bin, j * pi / m."""
        return torch.arange(self.m, dtype=torch.float64) * (math.pi / self.m)
