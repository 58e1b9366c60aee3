"""Form2Fit's networks (Zakka et al. 2020, a baseline of Table 1): affordances and descriptors.

* ``AffordanceFCN``: (B, C, H, W) -> logits (B, H, W), one per pixel: the pick affordance
  (where to pick) and, a second one, the place affordance (where something fits), neither
  conditioned on the other. An ``etn.nn.resnet.HourglassResNet`` with one output channel.
* ``DescriptorFCN``: a fully-convolutional net giving a D-dimensional descriptor to every
  pixel of its input, applied to crops around pixels: the descriptor of pixel (u, v) is the
  unit vector at the centre of the net's output on the (crop_size + 1)-pixel crop centred on
  (u, v) (``etn.models.preprocess.crop_around``). ``pick_descriptors`` gives the pick pixel's
  descriptor with the crop turned by each of the R angles +2 pi k / R (as
  ``etn.models.transporter.TransporterPlace`` turns its crop: cut with a margin, lifted by
  ``etn.nn.rotate.lift``, cut to size), i.e. the picked object as it looks after turning by
  rotation bin k; ``place_descriptors`` the (unturned) descriptor of place pixels.

Matching the two, rotation bin k scores ``-|d_pick(k) - d_place|^2 / MATCH_TEMPERATURE``
(``match_logits``), so the rotation of a place is chosen by the descriptors, as in Form2Fit.
Working on crops (R crops of 65 x 65 around the pick instead of R rotated scenes) is our
economy: a place candidate's descriptor then sees the scene within the crop only.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from etn.models.preprocess import crop_around
from etn.models.transporter import PICK_HEAD_GAIN, _center_crop, _crop_geometry
from etn.nn.resnet import HourglassResNet
from etn.nn.rotate import lift

#: Descriptor dimensions D.
DESCRIPTOR_DIM = 16
#: Softmax temperature of the match logits between unit descriptors (their squared distances
#: lie in [0, 4], so the logits span [-40, 0]).
MATCH_TEMPERATURE = 0.1


class AffordanceFCN(nn.Module):
    """(B, C, H, W) -> per-pixel logits (B, H, W)."""

    def __init__(self, widths: str | Sequence[int] = "lite", in_channels: int = 4):
        super().__init__()
        self.net = HourglassResNet(in_channels, 1, widths, head_gain=PICK_HEAD_GAIN)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)[:, 0]


class DescriptorFCN(nn.Module):
    """Per-pixel unit descriptors of crops, and the pick's under R rotations (module docstring)."""

    def __init__(self, widths: str | Sequence[int] = "lite", dim: int = DESCRIPTOR_DIM, n_rotations: int = 36,
                 crop_size: int = 64, in_channels: int = 4):
        super().__init__()
        self.radius, self.context_radius, _ = _crop_geometry(crop_size, dim)
        self.dim, self.n_rotations, self.crop_size = int(dim), int(n_rotations), int(crop_size)
        self.net = HourglassResNet(in_channels, dim, widths)

    def centre(self, crops: torch.Tensor) -> torch.Tensor:
        """Crops (N, C, S, S), S = crop_size + 1 -> unit descriptors of their centre pixels (N, D)."""
        r = self.radius
        return F.normalize(self.net(crops)[:, :, r, r], dim=1)

    def pick_descriptors(self, obs: torch.Tensor, pick_uv: torch.Tensor) -> torch.Tensor:
        """obs (B, C, H, W), pick_uv (B, 2) -> (B, R, D): the pick crop turned by +2 pi k / R."""
        b = obs.shape[0]
        side = 2 * self.radius + 1
        context = crop_around(obs, pick_uv, self.context_radius)
        turned = _center_crop(lift(context, self.n_rotations), side, side)  # (B, R, C, S, S)
        return self.centre(turned.flatten(0, 1)).view(b, self.n_rotations, self.dim)

    def place_descriptors(self, obs: torch.Tensor, place_uv: torch.Tensor) -> torch.Tensor:
        """obs (B, C, H, W), place_uv (B, 2) -> (B, D)."""
        return self.centre(crop_around(obs, place_uv, self.radius))

    def match_logits(self, obs: torch.Tensor, pick_uv: torch.Tensor, place_uv: torch.Tensor) -> torch.Tensor:
        """(B, R): how well the pick, turned by rotation bin k, matches the place (higher: better)."""
        d_pick = self.pick_descriptors(obs, pick_uv)
        d_place = self.place_descriptors(obs, place_uv)
        return -((d_pick - d_place[:, None]) ** 2).sum(-1) / MATCH_TEMPERATURE
