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

``half_turns=True`` (both functions) says that the second half of each sample's kernels is
the first turned by 180 degrees, ``kernels[:, r + R/2] == kernels[:, r].flip(-2, -1)``, as
``etn.nn.rotate.lift`` makes them for an even R: only the first half is transformed, and both
halves' correlations come from it (the result equals the plain one to float rounding: 2e-14
relative in float64, gradients too). For the place geometry (36 rotations x 3 channels of
65x65, a 320x160 map, border 32, 2 threads) the forward took 27.5 ms instead of 33.5 and
forward + backward 59.5 ms instead of 90. The caller vouches for that relation; the second
half's values are not read (nor their gradients written).

``correlate_bordered`` is ``correlate`` of features whose border is known to be zeros (the
equivariant place's ``pad(phi(o))``): it never builds the padded map, and its FFTs only need
to be as long as the features plus *one* border, not two, rounded up to a 5-smooth length
(2^a 3^b 5^c, the sizes pocketfft is fastest on). For the place geometry (a 320x160 map, a
65x65 kernel, border 32) that is 360x192 instead of 384x224: the forward correlation of 36
rotations x 3 channels took 0.055 s instead of 0.15 s on one CPU thread.
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F


def _check(features: torch.Tensor, kernels: torch.Tensor, border: int = 0, half_turns: bool = False) -> None:
    if features.dim() != 4 or kernels.dim() != 5:
        raise ValueError(
            f"expected features (B, C, H, W) and kernels (B, R, C, h, w), got {tuple(features.shape)} "
            f"and {tuple(kernels.shape)}"
        )
    if features.shape[0] != kernels.shape[0] or features.shape[1] != kernels.shape[2]:
        raise ValueError(
            f"batch or channel mismatch: features {tuple(features.shape)}, kernels {tuple(kernels.shape)}"
        )
    if kernels.shape[-2] > features.shape[-2] + 2 * border or kernels.shape[-1] > features.shape[-1] + 2 * border:
        raise ValueError("kernels are larger than the features they are correlated with")
    if half_turns and kernels.shape[1] % 2:
        raise ValueError(f"half_turns needs an even number of kernels per sample, got {kernels.shape[1]}")


def correlate(features: torch.Tensor, kernels: torch.Tensor, half_turns: bool = False) -> torch.Tensor:
    """Valid cross-correlation by FFT; see the module docstring for shapes and ``half_turns``."""
    _check(features, kernels, half_turns=half_turns)
    return _fft_correlate(features, kernels, 0, tuple(features.shape[-2:]), half_turns)


def fast_fft_length(n: int) -> int:
    """The smallest 5-smooth integer (2^a 3^b 5^c) >= n, n >= 1."""
    if n < 1:
        raise ValueError(f"an FFT length must be positive, got {n}")
    m = n
    while True:
        k = m
        for p in (2, 3, 5):
            while k % p == 0:
                k //= p
        if k == 1:
            return m
        m += 1


def correlate_bordered(features: torch.Tensor, kernels: torch.Tensor, border: int, half_turns: bool = False) -> torch.Tensor:
    """``correlate(F.pad(features, (border,) * 4), kernels)`` without building the padded map.

    features: (B, C, H, W), the map *inside* a frame of zeros ``border`` wide on every side;
    kernels: (B, R, C, h, w). Returns (B, R, H + 2 border - h + 1, W + 2 border - w + 1), equal
    to the padded correlation up to float rounding (tests/nn/test_correlation.py).

    Why the FFTs are shorter: along an axis of length N >= H + border, the wrapped indices of the
    circular correlation (those that would fall in the left/top border, -border .. -1) land
    on the zeros past the map, so they add nothing (``_fft_correlate``).
    """
    if border < 0:
        raise ValueError(f"border must be >= 0, got {border}")
    _check(features, kernels, border, half_turns)
    hs, ws = features.shape[-2:]
    h, w = kernels.shape[-2:]
    oh, ow = hs + 2 * border - h + 1, ws + 2 * border - w + 1
    lengths = (fast_fft_length(max(hs + border, oh, h)), fast_fft_length(max(ws + border, ow, w)))
    return _fft_correlate(features, kernels, border, lengths, half_turns)


def _fft_correlate(features: torch.Tensor, kernels: torch.Tensor, border: int, lengths: tuple[int, int],
                   half_turns: bool = False) -> torch.Tensor:
    """The bordered correlation by circular convolution on FFTs of ``lengths`` (N_h, N_w).

    With the kernel flipped, kf[y] = k[h-1-y], the circular convolution d[m] = sum_y
    f[(m - y) mod N] kf[y] equals sum_y f[(m - h + 1 + y) mod N] k[y], so output row i (padded
    coordinates i + y, unpadded i + y - border) is d[i + h - 1 - border] whenever no wrapped
    index meets a non-zero (N >= H + border, and N >= H for border 0). Convolving with the
    flipped kernel instead of multiplying by a conjugate spectrum, the kernels' FFT done on
    their h rows only (``rfft`` along the rows, then ``fft`` of the columns padded to N_h), and
    the channel sum as a plain product-and-sum took a lite training step's correlation (36 x 3
    kernels of 65x65, 360x192 FFTs) from 0.25-0.26 s to 0.12-0.16 s of forward + backward on one
    CPU thread.
    """
    nh, nw = lengths
    hs, ws = features.shape[-2:]
    h, w = kernels.shape[-2:]
    oh, ow = hs + 2 * border - h + 1, ws + 2 * border - w + 1
    f_hat = torch.fft.rfft2(features, s=(nh, nw))  # (B, C, Nh, Nw//2+1)
    if half_turns:
        # Kernel r + R/2 is kernel r turned by 180 degrees, i.e. flipped on both axes, so the
        # flipped kernel it is convolved with is kernel r itself. And for a real kernel the
        # spectrum of its flip is a phase times the conjugate spectrum, FFT(k[h-1-y, w-1-x])
        # = w_h^(u(h-1)) w_w^(v(w-1)) conj(FFT(k)), w_N = exp(-2 pi i / N); the phase goes onto
        # the features' spectrum. One FFT per kernel pair: half of the kernel transforms.
        half = kernels.shape[1] // 2
        k_hat = torch.fft.fft(torch.fft.rfft(kernels[:, :half], n=nw, dim=-1), n=nh, dim=-2)  # (B, R/2, C, ...)
        f_turned = f_hat * _flip_phase(h, w, nh, nw, f_hat.dtype, f_hat.device)
        spectra = torch.cat(((f_turned.unsqueeze(1) * k_hat.conj()).sum(2), (f_hat.unsqueeze(1) * k_hat).sum(2)), 1)
    else:
        k_hat = torch.fft.fft(torch.fft.rfft(kernels.flip(-2, -1), n=nw, dim=-1), n=nh, dim=-2)  # (B, R, C, Nh, Nw//2+1)
        spectra = (f_hat.unsqueeze(1) * k_hat).sum(2)
    d = torch.fft.irfft2(spectra, s=(nh, nw))  # (B, R, Nh, Nw)
    sh, sw = h - 1 - border, w - 1 - border
    if 0 <= sh and sh + oh <= nh and 0 <= sw and sw + ow <= nw:
        return d[..., sh : sh + oh, sw : sw + ow]
    return torch.roll(d, shifts=(-sh, -sw), dims=(-2, -1))[..., :oh, :ow]


@functools.lru_cache(maxsize=16)
def _flip_phase(h: int, w: int, nh: int, nw: int, dtype: torch.dtype, device) -> torch.Tensor:
    """exp(-2 pi i (u (h-1) / Nh + v (w-1) / Nw)) over the half spectrum, (Nh, Nw//2+1) complex.

    Built once per geometry, dtype and device (a constant: callers only read it)."""
    u = torch.arange(nh, dtype=torch.float64, device=device)[:, None] * ((h - 1) / nh)
    v = torch.arange(nw // 2 + 1, dtype=torch.float64, device=device)[None, :] * ((w - 1) / nw)
    return torch.polar(torch.ones((), dtype=torch.float64, device=device), -2.0 * math.pi * (u + v)).to(dtype)


def correlate_direct(features: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
    """Reference implementation with ``F.conv2d`` (grouped over the batch)."""
    _check(features, kernels)
    b, c, hp, wp = features.shape
    _, r, _, h, w = kernels.shape
    out = F.conv2d(features.reshape(1, b * c, hp, wp), kernels.reshape(b * r, c, h, w), groups=b)
    return out.reshape(b, r, hp - h + 1, wp - w + 1)
