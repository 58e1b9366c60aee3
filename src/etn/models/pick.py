"""Equivariant pick-position model f_p."""

from __future__ import annotations

import torch
import torch.nn as nn

from etn.models.config import ModelConfig
from etn.nn.unet import EquivariantUNet

__all__ = ["EquivariantPick"]


class EquivariantPick(nn.Module):
    """f_p: observation -> pick-position logits, C_n-equivariant (paper eq. f_p(T_g o) = T_g f_p(o)).

    forward(obs (B, C, H, W) float, from ``preprocess``; C = ``config.in_channels``) -> logits (B, H, W).
    The image-wide softmax is left to the loss / the policy
    (p(u, v) = softmax(logits.flatten(1))). H and W must be multiples of 16.
    """

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = config or ModelConfig()
        c = self.config
        self.net = EquivariantUNet(c.group_order, c.in_channels, 1, c.unet_widths, c.kernel_size, c.padding,
                                   c.unet_head_input)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)[:, 0]
