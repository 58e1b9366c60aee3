"""Cross-correlation of dense features with per-sample kernels (the Transporter's place step).

Shapes
------
features: (B, C, Hp, Wp)     dense features of the scene with a border, pad(phi(o)) or phi(pad(o))
kernels:  (B, R, C, h, w)    R kernels per sample (one per place rotation), Psi(c)
returns:  (B, R, Hp-h+1, Wp-w+1)
    out[b, r, i, j] = sum_{c, y, x} features[b, c, i+y, j+x] * kernels[b, r, c, y, x]

``correlate`` uses FFTs (``torch.fft.rfft2``): for 64x64 kernels it is several
times faster than ``F.conv2d`` in forward+backward on the CPU and avoids its
slow channels-last backward. ``correlate_direct`` is the plain reference used
by the tests.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def _check(features: torch.Tensor, kernels: torch.Tensor) -> None:
    if features.dim() != 4 or kernels.dim() != 5:
        raise ValueError(
            f"expected features (B, C, H, W) and kernels (B, R, C, h, w), got {tuple(features.shape)} "
            f"and {tuple(kernels.shape)}"
        )
    if features.shape[0] != kernels.shape[0] or features.shape[1] != kernels.shape[2]:
        raise ValueError(
            f"batch or channel mismatch: features {tuple(features.shape)}, kernels {tuple(kernels.shape)}"
        )
    if kernels.shape[-2] > features.shape[-2] or kernels.shape[-1] > features.shape[-1]:
        raise ValueError("kernels are larger than the features they are correlated with")


def correlate(features: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
    """Valid cross-correlation by FFT; see the module docstring for shapes."""
    _check(features, kernels)
    hp, wp = features.shape[-2:]
    h, w = kernels.shape[-2:]
    f_hat = torch.fft.rfft2(features, s=(hp, wp))  # (B, C, Hp, Wp//2+1)
    k_hat = torch.fft.rfft2(kernels, s=(hp, wp))  # (B, R, C, Hp, Wp//2+1)
    # Correlation is convolution with the conjugate spectrum; sum over channels.
    prod = torch.einsum("bchw,brchw->brhw", f_hat, k_hat.conj())
    out = torch.fft.irfft2(prod, s=(hp, wp))
    return out[..., : hp - h + 1, : wp - w + 1]


def correlate_direct(features: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
    """Reference implementation with ``F.conv2d`` (grouped over the batch)."""
    _check(features, kernels)
    b, c, hp, wp = features.shape
    _, r, _, h, w = kernels.shape
    out = F.conv2d(features.reshape(1, b * c, hp, wp), kernels.reshape(b * r, c, h, w), groups=b)
    return out.reshape(b, r, hp - h + 1, wp - w + 1)
