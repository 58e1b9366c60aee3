"""The regression baselines' networks (Table 1, after Zeng et al. 2020): Conv-MLP and GT-State MLP.

Both regress poses with a Gaussian mixture (``etn.nn.mdn``); what the numbers mean (pose
vectors, the state's encoding) is the agents' (``etn.agents.regression``).

* ``MixtureMLP(in_features, dim)``: features (B, F) -> mixture parameters over (B, dim): an
  MLP of ``HIDDEN`` ReLU layers (3 x 128, a small MLP like Zeng et al.'s) and a head of
  ``MIXTURES`` diagonal Gaussians.
* ``ConvMLP(widths)``: the heightmap (B, C, H, W) (``etn.models.preprocess``) through a strided
  convolutional encoder (a 3x3 stride-2 stem, then one ``etn.nn.resnet.ResidualBlock`` of
  stride 2 per further width: maps 2^len(widths) times smaller), a 1x1 convolution to
  ``keypoints`` feature maps, the spatial soft-argmax (``etn.nn.spatial_softmax``, Levine et
  al. 2016: each map's expected (row, col)), and a ``MixtureMLP`` of the 2 * keypoints
  coordinates -> mixture parameters over ``dim`` numbers.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from etn.nn.mdn import MixtureDensity
from etn.nn.mlp import mlp
from etn.nn.resnet import ResidualBlock, resolve_widths
from etn.nn.spatial_softmax import SpatialSoftArgmax

#: Hidden layer widths of the MLPs, and mixture components of their heads.
HIDDEN = (128, 128, 128)
MIXTURES = 8
#: Feature maps the Conv-MLP's soft-argmax turns into coordinates.
KEYPOINTS = 32
#: Initial temperature of that softmax (learned from there). At initialisation the keypoint maps
#: have a std of ~0.1 (lite, block-insertion scenes): at temperature 1 every softmax is nearly
#: uniform and the expected coordinates differ between scenes by 0.004 (a scene-blind start, in
#: which a 2-demo fit gave both scenes the same action); at 0.05 they differ by 0.3.
KEYPOINT_TEMPERATURE = 0.05


class MixtureMLP(nn.Module):
    """features (B, in_features) -> (logits (B, k), means (B, k, dim), log_std (B, k, dim))."""

    def __init__(self, in_features: int, dim: int, hidden: Sequence[int] = HIDDEN, k: int = MIXTURES):
        super().__init__()
        self.in_features, self.dim = int(in_features), int(dim)
        self.body = mlp(in_features, hidden)
        self.head = MixtureDensity(int(hidden[-1]), dim, k)

    def forward(self, x: torch.Tensor):
        if x.dim() != 2 or x.shape[1] != self.in_features:
            raise ValueError(f"expected (B, {self.in_features}) features, got {tuple(x.shape)}")
        return self.head(self.body(x))


class ConvMLP(nn.Module):
    """(B, in_channels, H, W) -> mixture parameters over ``dim`` numbers (see the module docstring)."""

    def __init__(self, widths: str | Sequence[int] = "lite", dim: int = 8, in_channels: int = 4,
                 keypoints: int = KEYPOINTS, hidden: Sequence[int] = HIDDEN, k: int = MIXTURES):
        super().__init__()
        widths = resolve_widths(widths)
        self.in_channels = int(in_channels)
        self.stem = nn.Conv2d(in_channels, widths[0], 3, stride=2, padding=1)
        nn.init.kaiming_normal_(self.stem.weight, nonlinearity="relu")
        nn.init.zeros_(self.stem.bias)
        self.encoder = nn.Sequential(*(ResidualBlock(a, b, stride=2) for a, b in zip(widths[:-1], widths[1:])))
        self.keypoints = nn.Conv2d(widths[-1], keypoints, 1)
        self.soft_argmax = SpatialSoftArgmax(KEYPOINT_TEMPERATURE)
        self.head = MixtureMLP(2 * keypoints, dim, hidden, k)

    def forward(self, obs: torch.Tensor):
        if obs.dim() != 4 or obs.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W), got {tuple(obs.shape)}")
        h = self.encoder(torch.relu(self.stem(obs)))
        points = self.soft_argmax(self.keypoints(h))  # (B, K, 2)
        return self.head(points.flatten(1))
