"""The arithmetic precision of the networks: one owner for ``fp32`` and ``bf16``.

``PRECISIONS``
    ``"fp32"`` (the default): every op in float32. The symmetry tests hold to float32
    rounding (``tests/nn``, ``tests/models``).
    ``"bf16"``: the networks run under ``torch.autocast(dtype=torch.bfloat16)``: convolutions
    and matrix products take bfloat16 inputs (8-bit mantissa) and accumulate in float32; the
    parameters, their gradients and Adam's moments stay float32, and so do the ops autocast
    keeps in float32 (the FFT correlation of the place step, the softmax and cross-entropy).
    The last layer of every network (``float32_head``: the U-Nets', the ResNets', f_theta's) runs
    in float32, so the pick and place logits, and their argmax, are not rounded to 8 bits.
    The outputs differ from fp32 by about 1e-2 relative. The symmetry is kept up to that rounding:
    the expanded filters are exactly symmetric in bfloat16 too (rounding is elementwise, so it
    commutes with the pixel permutation of a grid rotation), but a convolution sums a turned map
    in another order, and a float32 sum near a rounding boundary can round to the neighbouring
    bfloat16, so a rotated input gives the rotated output to ~1e-3 of its scale (3.5e-3 at most
    in ``tests/nn/test_precision.py``; fp32: 3e-7), never more than bf16's own deviation from fp32.

``bf16`` pays where the hardware multiplies bfloat16 natively: a CUDA GPU of compute
capability 8.0 or more, or a CPU with AVX512-BF16 or AMX (``native_bf16``). Elsewhere torch
emulates it and it is far slower than fp32 (a lite training step took 53 s against 1.3 s on
an AVX2 CPU); ``check_precision`` says so in a warning.

The precision of a run is ``TrainConfig.precision`` (saved with it; a resume may change it),
and of an agent ``etn.agents.agent.BaseAgent.precision``: ``BaseAgent.autocast()`` is the one
context that training (``etn.train``), the policy (``etn.policy.Policy``) and the benchmarks
enter around the networks.
"""

from __future__ import annotations

import contextlib
import warnings

PRECISIONS = ("fp32", "bf16")

__all__ = ["PRECISIONS", "autocast", "check_precision", "float32_head", "native_bf16"]


def check_precision(precision: str, device=None, warn: bool = True) -> str:
    """``precision`` if it is one of ``PRECISIONS``, else a ``ValueError`` naming the choices.

    With ``device`` (a ``torch.device`` or its name) and ``warn``, a bf16 request on hardware
    that only emulates bfloat16 gets a one-line ``UserWarning`` (it runs, slowly).
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "bf16" and device is not None and warn and not native_bf16(device):
        warnings.warn(f"bf16 is emulated on this {_device_type(device).upper()} (no native bfloat16 "
                      "arithmetic): expect it to be much slower than fp32", stacklevel=2)
    return precision


def native_bf16(device) -> bool:
    """True when ``device`` multiplies bfloat16 in hardware (CPU: AVX512-BF16 or AMX; CUDA: sm_80+)."""
    import torch

    kind = _device_type(device)
    if kind == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported(including_emulation=False)
    if kind == "cpu":  # torch's own CPU feature checks (cpuinfo)
        return bool(torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported())
    return False


def autocast(device, precision: str):
    """The context to run the networks in at ``precision`` on ``device`` (``contextlib.nullcontext`` for fp32)."""
    check_precision(precision, warn=False)
    if precision == "fp32":
        return contextlib.nullcontext()
    import torch

    return torch.autocast(_device_type(device), dtype=torch.bfloat16)


def _device_type(device) -> str:
    return device.type if hasattr(device, "type") else str(device).split(":")[0]


def float32_head(head, x):
    """``head(x)`` in float32: with autocast off (and ``x`` cast back to float32) where it is on.

    For the last layer of a network, whose outputs are logits: an argmax over logits rounded to
    bfloat16 (8-bit mantissa) would see ties among the best cells and take the first in raster
    order. Outside autocast it is just ``head(x)``.
    """
    import torch

    kind = x.device.type
    if not torch.is_autocast_enabled(kind):
        return head(x)
    with torch.autocast(kind, enabled=False):
        return head(x.float())
