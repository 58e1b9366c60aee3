"""The Transporter Net's plain (non-equivariant) fully-convolutional hourglass ResNet.

The encoder halves the resolution at every stage with a strided residual block,
the decoder doubles it back with bilinear upsampling followed by a residual
block; there are no long U-Net skips (the Transporter's ResNet is a plain
hourglass). Any input size works: each upsampling step targets the size of the
matching encoder stage, so odd sizes round-trip exactly.

Shapes
------
input:  (B, in_channels, H, W)
output: (B, out_channels, H, W)

Widths
------
``WIDTHS["default"] = (64, 128, 256, 512)`` is close to the Transporter paper's ResNet
(about 7.4 M parameters for 4 -> 1 channels); ``WIDTHS["lite"]`` divides every width
by 4 (about 16x fewer parameters and MACs) so that the baseline trains on a CPU.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

from etn.precision import float32_head

#: Channel widths of the stages, full resolution first.
WIDTHS: dict[str, tuple[int, ...]] = {
    "default": (64, 128, 256, 512),
    "lite": (16, 32, 64, 128),
}


def resolve_widths(widths: str | Sequence[int]) -> tuple[int, ...]:
    """A size name ("lite", "default") or an explicit tuple -> tuple of stage widths."""
    if isinstance(widths, str):
        try:
            return WIDTHS[widths]
        except KeyError:
            raise ValueError(f"unknown size {widths!r}; expected one of {sorted(WIDTHS)}") from None
    widths = tuple(int(w) for w in widths)
    if not widths or min(widths) < 1:
        raise ValueError(f"widths must be a non-empty tuple of positive ints, got {widths}")
    return widths


class ResidualBlock(nn.Module):
    """Two 3x3 convolutions with an identity (or 1x1 projection) shortcut.

    (B, c_in, H, W) -> (B, c_out, ceil(H/stride), ceil(W/stride)).

    No normalisation layer: the Transporter trains at batch size 1, where batch
    statistics are meaningless. Instead the branch's last convolution starts at
    zero, so at initialisation every block is its shortcut and the activations do
    not grow with depth (the "zero-init residual" trick).
    """

    def __init__(self, c_in: int, c_out: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=1)
        self.stride = stride
        self.shortcut: nn.Module
        if stride != 1 or c_in != c_out:
            # A 1x1 projection of the even pixels, the same as a stride-2 1x1 conv: torch 2.13's
            # channels-last bfloat16 backward of a strided 1x1 conv with <= 8 input channels
            # corrupts the heap (tests/nn/test_resnet.py), the slice-then-conv does not.
            self.shortcut = nn.Conv2d(c_in, c_out, 1)
        else:
            self.shortcut = nn.Identity()
        nn.init.kaiming_normal_(self.conv1.weight, nonlinearity="relu")
        nn.init.zeros_(self.conv1.bias)
        nn.init.zeros_(self.conv2.weight)
        nn.init.zeros_(self.conv2.bias)
        if isinstance(self.shortcut, nn.Conv2d):
            # Linear map feeding a ReLU: unit gain keeps the activation scale.
            nn.init.kaiming_normal_(self.shortcut.weight, nonlinearity="linear")
            nn.init.zeros_(self.shortcut.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv2(F.relu(self.conv1(x)))
        skip = x[..., :: self.stride, :: self.stride] if self.stride != 1 else x
        return F.relu(y + self.shortcut(skip))


class HourglassResNet(nn.Module):
    """Fully-convolutional encoder-decoder ResNet, (B, in_channels, H, W) -> (B, out_channels, H, W).

    Layout for ``widths = (w0, w1, ..., wL)``:
    stem 3x3 conv (in -> w0), a residual block at w0, then for i = 1..L a strided
    residual block (w_{i-1} -> w_i, stride 2) plus ``blocks - 1`` more at w_i;
    the decoder mirrors it (bilinear x2 upsampling, residual block w_i -> w_{i-1});
    a last residual block at w0 and a 1x1 head (w0 -> out_channels).

    The head's initial weights have standard deviation ``head_gain / sqrt(w0)``
    (fan-in scaling, so lite and default widths start alike): small enough that
    the initial logits are near uniform (cross-entropy near ln(number of
    classes)), but not zero, which would start the bilinear place score
    (phi . psi) at a saddle with zero gradient and slow the pick net's start.
    """

    def __init__(
        self,
        in_channels: int = 4,
        out_channels: int = 1,
        widths: str | Sequence[int] = "default",
        blocks: int = 1,
        head_gain: float = 1.0,
    ):
        super().__init__()
        widths = resolve_widths(widths)
        if blocks < 1:
            raise ValueError("blocks must be >= 1")
        self.widths = widths
        self.in_channels = in_channels
        self.out_channels = out_channels
        w0 = widths[0]
        self.stem = nn.Conv2d(in_channels, w0, 3, padding=1)
        nn.init.kaiming_normal_(self.stem.weight, nonlinearity="relu")
        nn.init.zeros_(self.stem.bias)
        self.enc0 = ResidualBlock(w0, w0)
        self.down = nn.ModuleList()
        for c_prev, c in zip(widths[:-1], widths[1:]):
            stage = [ResidualBlock(c_prev, c, stride=2)] + [ResidualBlock(c, c) for _ in range(blocks - 1)]
            self.down.append(nn.Sequential(*stage))
        self.up = nn.ModuleList(ResidualBlock(c, c_prev) for c_prev, c in zip(widths[:-1], widths[1:]))
        self.final = ResidualBlock(w0, w0)
        self.head = nn.Conv2d(w0, out_channels, 1)
        nn.init.normal_(self.head.weight, std=head_gain / w0**0.5)
        nn.init.zeros_(self.head.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_channels, H, W) -> (B, out_channels, H, W)."""
        x = self.enc0(F.relu(self.stem(x)))
        sizes = []
        for stage in self.down:
            sizes.append(x.shape[-2:])
            x = stage(x)
        # Decode deepest first; upsample to the recorded encoder size (not a plain x2)
        # so that odd sizes come back exactly.
        for block, size in zip(reversed(self.up), reversed(sizes)):
            x = F.interpolate(x, size=size, mode="bilinear", align_corners=False)
            x = block(x)
        return float32_head(self.head, self.final(x))  # float32 logits under bf16 autocast (etn.precision)


def count_parameters(module: nn.Module) -> int:
    """Number of trainable scalars in ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
