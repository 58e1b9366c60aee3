"""Spatial soft-argmax (Levine et al. 2016): each feature map -> the expected (row, col) of its softmax.

``SpatialSoftArgmax()(x)``: (B, C, H, W) -> (B, C, 2), the expected (row, col) of each channel
under softmax(x / temperature) over its H x W cells, both in [-1, 1] (-1: the centre of the
first row or column, +1: the last). The temperature is learned (started at 1).
"""

from __future__ import annotations

import torch
from torch import nn


class SpatialSoftArgmax(nn.Module):
    def __init__(self, temperature: float = 1.0):
        super().__init__()
        self.log_temperature = nn.Parameter(torch.tensor(float(temperature)).log())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() != 4:
            raise ValueError(f"expected (B, C, H, W), got {tuple(x.shape)}")
        b, c, h, w = x.shape
        p = torch.softmax(x.reshape(b, c, h * w) / self.log_temperature.exp(), dim=-1).view(b, c, h, w)
        rows = torch.linspace(-1.0, 1.0, h, device=x.device, dtype=x.dtype)
        cols = torch.linspace(-1.0, 1.0, w, device=x.device, dtype=x.dtype)
        return torch.stack(((p.sum(-1) * rows).sum(-1), (p.sum(-2) * cols).sum(-1)), dim=-1)
