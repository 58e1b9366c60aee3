"""The paper's equivariant residual U-Net (f_p, phi and psi), C_n-equivariant rho_0 -> rho_0.

Architecture (18 equivariant conv layers, "Model Architecture Details" of the paper)::

    x0 = relu(lift(x))            trivial(in) -> w0 regular fields            H
    e1 = Res(pool(x0))            w0 -> w1                                    H/2
    e2 = Res(pool(e1))            w1 -> w2                                    H/4
    e3 = Res(pool(e2))            w2 -> w3                                    H/8
    e4 = Res(pool(e3))            w3 -> w4                                    H/16
    d3 = Res(cat(up(e4), e3))     w4 + w3 -> w3                               H/8
    d2 = Res(cat(up(d3), e2))     w3 + w2 -> w2                               H/4
    d1 = Res(cat(up(d2), e1))     w2 + w1 -> w1                               H/2
    d0 = Res(cat(up(d1), x0))     w1 + w0 -> w0                               H
    out = head(d0)                w0 regular -> out_channels trivial (3x3 conv)

with ``widths = (w0, w1, w2, w3, w4)`` in *regular fields* (channels = fields * n),
Res = two 3x3 equivariant convs + skip, max-pooling in the encoder and bilinear
upsampling in the decoder (concatenation skips, a direct sum of regular fields).

What the head reads (``head_input``, ``HEAD_INPUTS``): "leaky" (the default),
leaky_relu(y + skip(x)) of the last block with slope ``LEAKY_SLOPE``; "relu", relu(y + skip(x));
"sum", y + skip(x). With "relu" the whole network goes constant, and gets no gradient again,
once every unit of that last block is off on every pixel (w0 fields, so w0 independent units per
pixel: 4 in the lite preset): its output is the head's bias. That happened to psi of a lite
goal-stack agent at one of 16 initialisation seeds (off from step 10 on), leaving the place angle
known only mod 90 degrees. With "leaky" (or "sum") the head always sees the input through the
concatenation skips, and its gradient reaches every layer (scaled by the slope where a unit is
off, which Adam's per-parameter step size undoes). "leaky" starts as "relu" does (the same
logit spread at initialisation; "sum" starts with larger place logits, and learned block-insertion
more slowly over the first 10 steps: the README's "Convergence").

Input sizes: each of H, W must be 0 or 1 modulo 16 (a ``ValueError`` otherwise; the
network does not pad). Even axes (e.g. 320, 160, 384) pool 2x2 and upsample with
``align_corners=False``; odd axes 16k+1 (e.g. the 65-pixel crops centred on a pixel)
pool with 3-wide windows at even positions and upsample with ``align_corners=True``.
Both keep the network exactly equivariant on the pixel grid for the rotations of
C_n that map the grid to itself (90 degrees for C4/C8, 180 degrees for C6).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from etn.nn.equivariant import REGULAR, TRIVIAL, EquivariantConv, ResidualBlock, cat_fields, max_pool, upsample
from etn.precision import float32_head

__all__ = ["HEAD_INPUTS", "EquivariantUNet", "check_unet_size"]

#: what the head reads from the last decoder block (module docstring)
HEAD_INPUTS = ("leaky", "relu", "sum")
#: the negative slope of the "leaky" head input
LEAKY_SLOPE = 0.01


def check_unet_size(h: int, w: int) -> None:
    """Raise ``ValueError`` unless H and W are each 0 or 1 modulo 16."""
    for name, s in (("H", h), ("W", w)):
        if s % 16 not in (0, 1) or s < 16:
            raise ValueError(
                f"equivariant U-Net input {name}={s} must be a multiple of 16 or one more than a "
                f"multiple of 16 (4 levels of exact 2x pooling); got H, W = {h}, {w}"
            )


class EquivariantUNet(nn.Module):
    """C_n-equivariant residual U-Net with trivial input and output fields.

    Parameters
    ----------
    n: group order (4, 6, 8, ...).
    in_channels: trivial input channels (4 for RGB-D).
    out_channels: trivial output channels k.
    widths: regular fields per level (w0..w4), see the module docstring.
    kernel_size: of the lifting conv and of the residual convs (odd).
    padding: of every conv, one of ``etn.nn.equivariant.PADDINGS``.
    head_input: ``HEAD_INPUTS``: the last block's leaky ReLU ("leaky"), its ReLU ("relu") or
        its sum y + skip(x) before either ("sum").

    forward: x (B, in_channels, H, W) float -> (B, out_channels, H, W).
    Equivariance: f(rot90(x, k)) == rot90(f(x), k) whenever 90*k degrees is in C_n.
    """

    def __init__(
        self,
        n: int = 6,
        in_channels: int = 4,
        out_channels: int = 1,
        widths: tuple[int, int, int, int, int] = (8, 16, 32, 64, 64),
        kernel_size: int = 3,
        padding: str = "zeros",
        head_input: str = "leaky",
    ):
        super().__init__()
        if head_input not in HEAD_INPUTS:
            raise ValueError(f"head_input must be one of {', '.join(HEAD_INPUTS)}, got {head_input!r}")
        if len(widths) != 5:
            raise ValueError(f"widths must have 5 entries (w0..w4), got {widths}")
        w0, w1, w2, w3, w4 = widths
        self.n, self.in_channels, self.out_channels, self.widths = n, in_channels, out_channels, tuple(widths)
        self.head_input = head_input
        self.lift = EquivariantConv(n, TRIVIAL, in_channels, REGULAR, w0, kernel_size, padding=padding)
        self.enc = nn.ModuleList(
            [
                ResidualBlock(n, a, b, REGULAR, kernel_size, padding)
                for a, b in ((w0, w1), (w1, w2), (w2, w3), (w3, w4))
            ]
        )
        self.dec = nn.ModuleList(
            [
                ResidualBlock(n, a + b, b, REGULAR, kernel_size, padding)
                for a, b in ((w4, w3), (w3, w2), (w2, w1), (w1, w0))
            ]
        )
        self.head = EquivariantConv(n, REGULAR, w0, TRIVIAL, out_channels, kernel_size, padding=padding)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W), got {tuple(x.shape)}")
        check_unet_size(x.shape[-2], x.shape[-1])
        h = F.relu(self.lift(x))
        skips = [h]
        for block in self.enc:
            h = block(max_pool(h))
            skips.append(h)
        skips.pop()  # the bottleneck output is h itself
        for i, block in enumerate(self.dec):
            s = skips.pop()
            last = i == len(self.dec) - 1
            h = block(cat_fields((upsample(h, s.shape[-2:]), s), self.n), relu=not last)
        if self.head_input == "relu":
            h = F.relu(h)
        elif self.head_input == "leaky":
            h = F.leaky_relu(h, LEAKY_SLOPE)
        return float32_head(self.head, h)  # logits in float32 under bf16 autocast (etn.precision)
