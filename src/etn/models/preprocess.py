"""Observation -> network input, and crops around pick pixels.

``preprocess``: RGB-D heightmaps to the normalised (B, 4, H, W) float tensor that all
models take (channels R, G, B, depth). The statistics are Ravens': colour in [0, 1]
has mean 0.18877631 and std 0.07276466 (all three channels), heights (metres above
the table) mean 0.00509261 and std 0.00903967.

``crop_around``: the crop convention shared by the pick-angle and place models.
A crop of *radius* r around pixel (u, v) is the (2r+1) x (2r+1) window
``obs[..., u-r : u+r+1, v-r : v+r+1]`` of the observation zero-padded by r on every
side, i.e. odd-sized and centred on the pixel itself, so that rotating the scene about
any pixel by a multiple of 90 degrees rotates the crop about its centre pixel exactly.
The models' ``crop_size`` s (even, Ravens' 64) is the crop's diameter: r = s / 2, and
the crop has s + 1 pixels per side (65 for 64).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

__all__ = ["COLOR_MEAN", "COLOR_STD", "DEPTH_MEAN", "DEPTH_STD", "preprocess", "crop_around"]

COLOR_MEAN = 0.18877631
COLOR_STD = 0.07276466
DEPTH_MEAN = 0.00509261
DEPTH_STD = 0.00903967


def preprocess(color, depth, device=None) -> torch.Tensor:
    """Normalise RGB-D heightmaps for the networks.

    color: uint8 (B, H, W, 3) or (H, W, 3), numpy or torch, values 0..255.
    depth: float32 (B, H, W) or (H, W), heights above the table in metres.
    Returns float32 (B, 4, H, W), contiguous (NCHW strides: channels-last inputs make
    conv/correlation backward passes many times slower on the CPU).
    """
    c = torch.as_tensor(np.asarray(color) if not torch.is_tensor(color) else color)
    d = torch.as_tensor(np.asarray(depth) if not torch.is_tensor(depth) else depth)
    if c.dim() == 3:
        c = c[None]
    if d.dim() == 2:
        d = d[None]
    if c.dim() != 4 or c.shape[-1] != 3:
        raise ValueError(f"color must be (B, H, W, 3) or (H, W, 3), got {tuple(c.shape)}")
    if d.shape != c.shape[:3]:
        raise ValueError(f"depth {tuple(d.shape)} does not match color {tuple(c.shape)}")
    if c.dtype != torch.uint8:
        raise ValueError(f"color must be uint8 0..255, got {c.dtype}")
    rgb = (c.to(torch.float32) / 255.0 - COLOR_MEAN) / COLOR_STD  # (B, H, W, 3)
    z = (d.to(torch.float32) - DEPTH_MEAN) / DEPTH_STD  # (B, H, W)
    out = torch.cat((rgb, z[..., None]), dim=-1).permute(0, 3, 1, 2).contiguous()
    return out if device is None else out.to(device)


def preprocess_stacked(color, depth, goal_color, goal_depth, device=None) -> torch.Tensor:
    """o_t || o_g for the goal-conditioned networks: ``preprocess`` of the scene, then of the
    goal image (same shapes and conventions), stacked on the channel axis: (B, 8, H, W)."""
    out = torch.cat((preprocess(color, depth), preprocess(goal_color, goal_depth)), dim=1)
    return out if device is None else out.to(device)


def crop_around(obs: torch.Tensor, uv: torch.Tensor, radius: int) -> torch.Tensor:
    """Odd crops centred on pixels, zero outside the observation.

    obs: (B, C, H, W); uv: (B, 2) integer (row u, column v), each inside the image;
    returns (B, C, 2*radius+1, 2*radius+1) with out[b, :, radius, radius] = obs[b, :, u, v],
    in obs's memory layout (channels-last for a channels-last obs, as the CPU networks run:
    ``etn.agents.agent.cpu_layout``), contiguous otherwise.
    """
    if obs.dim() != 4:
        raise ValueError(f"obs must be (B, C, H, W), got {tuple(obs.shape)}")
    uv = torch.as_tensor(uv, device=obs.device)
    if uv.dim() == 1:
        uv = uv[None]
    b, _, h, w = obs.shape
    if uv.shape != (b, 2):
        raise ValueError(f"uv must be (B, 2) = ({b}, 2), got {tuple(uv.shape)}")
    if uv.dtype.is_floating_point:
        raise ValueError("uv must be an integer tensor of pixel indices")
    uv = uv.long()
    if bool(((uv[:, 0] < 0) | (uv[:, 0] >= h) | (uv[:, 1] < 0) | (uv[:, 1] >= w)).any()):
        raise ValueError(f"pick pixels {uv.tolist()} outside the {h}x{w} observation")
    padded = F.pad(obs, (radius, radius, radius, radius))
    offs = torch.arange(2 * radius + 1, device=obs.device)
    rows = (uv[:, 0:1] + offs)[:, :, None]  # (B, S, 1), padded coordinates: u - r + r + i
    cols = (uv[:, 1:2] + offs)[:, None, :]  # (B, 1, S)
    bidx = torch.arange(b, device=obs.device)[:, None, None]
    crops = padded.permute(0, 2, 3, 1)[bidx, rows, cols]  # (B, S, S, C), contiguous
    if obs.is_contiguous(memory_format=torch.channels_last) and not obs.is_contiguous():
        return crops.permute(0, 3, 1, 2)  # channels-last as it stands
    return crops.permute(0, 3, 1, 2).contiguous()
