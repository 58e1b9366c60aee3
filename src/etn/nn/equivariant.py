"""C_n-steerable convolutions on plain tensors: the only module of ``etn`` that imports e2cnn.

e2cnn is used for one thing only: to compute the steerable kernel bases (the
analytic solutions of the constraint K(g x) = rho_out(g) K(x) rho_in(g)^-1,
sampled on the pixel grid). Everything else (weights, filter expansion, the
convolution, pooling, upsampling) is plain PyTorch, for three reasons:

* speed of construction: e2cnn's ``R2Conv`` builds string ids and attribute
  dicts for every basis element of every pair of fields (millions for a U-Net),
  which is what made the original implementation take minutes to start. Here a
  layer's fields are all of one kind, so one sampled block basis per
  (group order, input kind, output kind, kernel size) describes the whole layer;
  it is computed once per process (``functools.lru_cache``) and shared, as one
  tensor, by every layer that uses it.
* small checkpoints: the shared basis is a *non-persistent* buffer, so
  ``state_dict()`` holds only the learnable coefficients and biases.
* modules take and return ordinary ``torch.Tensor`` s.

Field kinds (named once, here)
------------------------------
``TRIVIAL``  rho_0, 1 channel per field (scalars, e.g. RGB-D input, logits).
``REGULAR``  rho_reg of C_n, n channels per field; a counter-clockwise rotation
             by 2*pi/n (as displayed, row 0 at the top, i.e. ``torch.rot90(x, 1,
             dims=(-2, -1))``) rolls the n channels of each field by +1
             (``torch.roll(y, 1, dim)``), measured in ``tests/nn``.
``QUOTIENT`` rho_quot of C_n / C_2, n/2 channels per field (period-pi signals,
             e.g. bilateral-symmetric gripper angles); the same rotation rolls
             the n/2 channels of a field by +1.

A tensor with F fields of kind k has F * field_size(k, n) channels, component-major:
channel = index within the field * F + field (all fields' component 0, then all fields'
component 1, ...). So a rotation rolls the tensor's channels, seen as (size, F), along the
size axis. This order lets the filter expansion write a channels-last filter directly, one
matrix product per output component (``EquivariantConv.filter``); ``cat_fields`` joins
tensors of one kind in it.

Equivariance on the pixel grid is exact for rotations that map the grid to
itself (multiples of 90 degrees that lie in C_n) and approximate otherwise.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

TRIVIAL = "trivial"
REGULAR = "regular"
QUOTIENT = "quotient"
KINDS = (TRIVIAL, REGULAR, QUOTIENT)

#: What a convolution sees beyond the edge of its input. ``"zeros"``: zero padding (Ravens'
#: and the authors' networks). ``"replicate"``: the edge pixel repeated, so a flat table
#: continues flat past the image edge and the network has no step to find the border by (with
#: zeros, a one-demo pick net learned to put its mass on the border: docs/CONVERGENCE.md).
#: Both commute with rotations of the square grid by 90 degrees, so the symmetry stays exact.
PADDINGS = ("zeros", "replicate")

__all__ = [
    "TRIVIAL",
    "REGULAR",
    "QUOTIENT",
    "PADDINGS",
    "field_size",
    "EquivariantConv",
    "ResidualBlock",
    "cat_fields",
    "max_pool",
    "replicate_pad",
    "upsample",
    "learnable_state_dict",
    "count_parameters",
]


def field_size(kind: str, n: int) -> int:
    """Number of channels of one field of ``kind`` for the group C_n."""
    if kind == TRIVIAL:
        return 1
    if kind == REGULAR:
        return n
    if kind == QUOTIENT:
        if n % 2:
            raise ValueError(f"the quotient C_n/C_2 needs an even n, got n={n}")
        return n // 2
    raise ValueError(f"unknown field kind {kind!r}; expected one of {KINDS}")


@functools.lru_cache(maxsize=None)
def _gspace(n: int):
    from e2cnn import gspaces  # imported lazily: only basis construction needs it

    return gspaces.Rot2dOnR2(n)


def _representation(n: int, kind: str):
    g = _gspace(n)
    if kind == TRIVIAL:
        return g.trivial_repr
    if kind == REGULAR:
        return g.regular_repr
    field_size(kind, n)  # validates
    return g.quotient_repr(2)


@functools.lru_cache(maxsize=None)
def _block_basis(n: int, in_kind: str, out_kind: str, kernel_size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Sampled steerable basis for one (input field, output field) block, and its He factors.

    Returns
    -------
    basis: float32 (b, o, i, k, k); b basis kernels mapping one input field (i channels)
        to one output field (o channels), e2cnn's default rings/bandlimit, normalised by e2cnn.
    he: float32 (b,); e2cnn's generalized He init for this block *per input field*:
        the std of coefficient j in a layer with F_in input fields is he[j] / sqrt(F_in)
        (same formula as ``e2cnn.nn.init.generalized_he_init``, vectorised).
    """
    from e2cnn.nn.modules.r2_conv.basisexpansion_singleblock import normalize_basis
    from e2cnn.nn.modules.r2_conv.r2convolution import compute_basis_params

    grid, basis_filter, rings, sigma, max_freq = compute_basis_params(kernel_size)
    kernel_basis = _gspace(n).build_kernel_basis(
        _representation(n, in_kind),
        _representation(n, out_kind),
        sigma=sigma,
        rings=rings,
        maximum_frequency=max_freq,
        maximum_offset=None,
    )
    # Same steps as e2cnn's SingleBlockBasisExpansion (bandlimit, sample, normalise, drop
    # elements that vanish on the grid), without its uint8-mask indexing, which newer
    # torch rejects for some bases (e.g. 1x1 regular -> trivial).
    mask = np.array([bool(basis_filter(a)) for a in kernel_basis], dtype=bool)
    attrs = [a for a, keep in zip(kernel_basis, mask) if keep]
    if not attrs:
        raise ValueError(f"empty steerable basis for C{n} {in_kind}->{out_kind}, k={kernel_size}")
    sampled = torch.as_tensor(kernel_basis.sample_masked(grid, mask=mask), dtype=torch.float64).permute(2, 0, 1, 3)
    sizes = torch.tensor([a["shape"][0] for a in attrs], dtype=sampled.dtype)
    sampled = normalize_basis(sampled.contiguous(), sizes)
    nonzero = (sampled**2).reshape(sampled.shape[0], -1).sum(1) > 1e-2
    if not bool(nonzero.any()):
        raise ValueError(f"steerable basis for C{n} {in_kind}->{out_kind}, k={kernel_size} vanishes on the grid")
    sampled = sampled[nonzero]
    attrs = [a for a, keep in zip(attrs, nonzero.tolist()) if keep]
    # e2cnn samples point s = row * k + col (row 0 at the top, y up), so a plain
    # reshape gives conv2d's (row, col) layout.
    b, o, i, _ = sampled.shape
    basis = sampled.reshape(b, o, i, kernel_size, kernel_size).to(torch.float32).contiguous()

    # generalized He init: std = 1 / sqrt(#distinct input irreps feeding the output irrep
    #                                     * #basis elements from that input irrep to it)
    names_per_out: dict[int, set] = {}
    count: dict[tuple, int] = {}
    for a in attrs:
        names_per_out.setdefault(a["out_irrep_idx"], set()).add(a["in_irrep"])
        key = (a["in_irrep"], a["out_irrep_idx"])
        count[key] = count.get(key, 0) + 1
    he = torch.tensor(
        [1.0 / math.sqrt(len(names_per_out[a["out_irrep_idx"]]) * count[(a["in_irrep"], a["out_irrep_idx"])]) for a in attrs],
        dtype=torch.float32,
    )
    return basis, he


@functools.lru_cache(maxsize=None)
def _basis_rows(n: int, in_kind: str, out_kind: str, kernel_size: int) -> torch.Tensor:
    """``_block_basis``'s basis as one matrix per output component: float32 (o, k * k * i, b),
    rows[j, (ky * k + kx) * i + c, e] = basis[e, j, c, ky, kx] (the order of a channels-last
    filter's (k, k, in) axes), shared by every layer of this block type."""
    basis, _ = _block_basis(n, in_kind, out_kind, kernel_size)
    b, o, i, k, _ = basis.shape
    return basis.permute(1, 3, 4, 2, 0).reshape(o, k * k * i, b).contiguous()


class _ExpandChannelsLast(torch.autograd.Function):
    """The expanded filter of ``EquivariantConv``, written in channels-last memory by one batched
    matrix product per output component; the backward takes one product per output field.

    forward(weight (F_out, F_in, b), rows (o, k * k * i, b) from ``_basis_rows``, k) ->
    filter (o * F_out, i * F_in, k, k), channels-last, component-major channels:
    filter[j * F_out + f, c * F_in + g, ky, kx] = sum_e weight[f, g, e] * basis[e, j, c, ky, kx].

    In memory the filter is (o, F_out, k * k * i, F_in), so the block of output component j is
    rows[j] @ weight[f].T for every field f at once, one ``bmm`` (rows[j] broadcast over f). With
    field-major channels the input fields would interleave with the components and every
    product would need a permuting copy, in either conv layout: for the default agent's 113 M
    bf16 filter values those copies took ~140 ms of a 2.3 s training step (docs/SPEED.md).
    """

    @staticmethod
    def forward(ctx, weight: torch.Tensor, rows: torch.Tensor, k: int) -> torch.Tensor:
        f_out, f_in, b = weight.shape
        o, m, _ = rows.shape
        out = torch.empty(o, f_out, m, f_in, dtype=weight.dtype, device=weight.device)
        coeff = weight.transpose(1, 2)  # (F_out, b, F_in), a view
        for j in range(o):
            torch.bmm(rows[j].expand(f_out, m, b), coeff, out=out[j])
        ctx.save_for_backward(rows)
        return out.view(o * f_out, k, k, m // (k * k) * f_in).permute(0, 3, 1, 2)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad: torch.Tensor):
        (rows,) = ctx.saved_tensors
        o, m, b = rows.shape
        f_out = grad.shape[0] // o
        # grad[f] as one (o * k * k * i, F_in) matrix per output field: a copy that moves runs of
        # k * k * i * F_in values (of a channels-last gradient), so that each field's coefficients
        # take one product, summed in float32 and rounded once (6 products summed in bf16, one
        # per component, were also 25% slower: 59 against 46 ms for the default agent's filters)
        g = grad.permute(0, 2, 3, 1).reshape(o, f_out, m, -1).transpose(0, 1).reshape(f_out, o * m, -1)
        lhs = rows.permute(2, 0, 1).reshape(b, o * m)  # (b, o * k * k * i), small
        acc = torch.bmm(lhs.expand(f_out, b, o * m), g)  # (F_out, b, F_in)
        return acc.transpose(1, 2), None, None


class EquivariantConv(nn.Module):
    """C_n-steerable convolution between fields of one kind each, on plain tensors.

    Parameters
    ----------
    n: group order of C_n.
    in_kind, out_kind: ``TRIVIAL`` / ``REGULAR`` / ``QUOTIENT``.
    in_fields, out_fields: number of fields.
    kernel_size: odd; the input is padded by ``kernel_size // 2`` on every side, so stride 1
        keeps H, W.
    padding: one of ``PADDINGS``, what the padded border holds (zeros or the edge repeated).
    stride: 1, or 2 on odd-sized inputs (samples the even positions, which a rotation
        of an odd-sized map permutes among themselves, so equivariance stays exact).
    bias: one bias per output field, shared by its channels (the only equivariant choice).

    forward: x (B, in_fields * |in_kind|, H, W) -> (B, out_fields * |out_kind|, H', W').

    Learnable parameters: ``weight`` (out_fields, in_fields, b) coefficients of the b
    basis kernels of each field pair, ``bias`` (out_fields,). The sampled basis is a
    shared, non-persistent buffer (not in ``state_dict``).
    """

    def __init__(
        self,
        n: int,
        in_kind: str,
        in_fields: int,
        out_kind: str,
        out_fields: int,
        kernel_size: int = 3,
        stride: int = 1,
        bias: bool = True,
        padding: str = "zeros",
    ):
        super().__init__()
        if padding not in PADDINGS:
            raise ValueError(f"padding must be one of {PADDINGS}, got {padding!r}")
        if kernel_size % 2 != 1:
            raise ValueError(f"kernel_size must be odd for exact equivariance, got {kernel_size}")
        if in_fields < 1 or out_fields < 1:
            raise ValueError("in_fields and out_fields must be positive")
        self.n, self.in_kind, self.out_kind = n, in_kind, out_kind
        self.in_fields, self.out_fields = in_fields, out_fields
        self.kernel_size, self.stride, self.padding = kernel_size, stride, padding
        self.in_size, self.out_size = field_size(in_kind, n), field_size(out_kind, n)
        self.in_channels = in_fields * self.in_size
        self.out_channels = out_fields * self.out_size

        basis, he = _block_basis(n, in_kind, out_kind, kernel_size)
        # Shared across layers (same storage); the tensors are constants, never written.
        self.register_buffer("basis", basis, persistent=False)
        self.register_buffer("basis_rows", _basis_rows(n, in_kind, out_kind, kernel_size), persistent=False)
        std = (he / math.sqrt(in_fields)).expand(out_fields, in_fields, -1)
        self.weight = nn.Parameter(torch.randn(out_fields, in_fields, basis.shape[0]) * std)
        self.bias = nn.Parameter(torch.zeros(out_fields)) if bias else None
        self._frozen = None  # (weight version key, filter), see filter()

    def filter(self, channels_last: bool = False) -> torch.Tensor:
        """The expanded conv2d filter, (out_channels, in_channels, k, k), channels component-major
        on both sides (the module docstring): filter[j * F_out + f, c * F_in + g] is the kernel
        from component c of input field g to component j of output field f.

        channels_last: the same values in ``torch.channels_last`` memory (strides of a contiguous
        (out, k, k, in) array), the layout a channels-last convolution reads. It is written by one
        matrix product per output component (``_ExpandChannelsLast``), with no permuting copy;
        the standard layout takes one copy after the product.

        Outside autograd (``torch.no_grad()``, e.g. ``Agent.act``) the filter is kept and
        reused until the weights change (an optimiser step, ``load_state_dict``, ``.to()``):
        the policy's repeated calls skip the expansion. With autograd on it is recomputed
        every call, so gradients always flow to the coefficients.
        """
        if torch.is_grad_enabled():
            self._frozen = None
            return self._expand(channels_last)
        w = self.weight
        autocast = torch.is_autocast_enabled(w.device.type) and torch.get_autocast_dtype(w.device.type)
        key = (w._version, w.data_ptr(), w.dtype, w.device, channels_last, autocast)  # autocast: the filter's dtype
        if self._frozen is None or self._frozen[0] != key:
            self._frozen = (key, self._expand(channels_last))
        return self._frozen[1]

    def _expand(self, channels_last: bool = False) -> torch.Tensor:
        # Under autocast the product runs in the autocast dtype, as a conv2d would (bf16 filters
        # are as exactly symmetric as float32 ones: tests/nn/test_precision.py).
        w = self.weight
        if torch.is_autocast_enabled(w.device.type):
            w = w.to(torch.get_autocast_dtype(w.device.type))
        k = self.kernel_size
        if channels_last:
            return _ExpandChannelsLast.apply(w, self.basis_rows.to(w.dtype), k)
        # (F_out, F_in, b) x (b, o, i, k, k) -> (o, F_out, i, F_in, k, k): a permuted view of the
        # product; the reshape is its one copy.
        full = torch.einsum("fgb,boikl->ofigkl", w, self.basis.to(w.dtype))
        return full.reshape(self.out_channels, self.in_channels, k, k)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] != self.in_channels:
            raise ValueError(f"expected {self.in_channels} input channels, got {x.shape[1]}")
        if self.stride != 1 and (x.shape[-2] % 2 == 0 or x.shape[-1] % 2 == 0):
            raise ValueError("strided equivariant convs need odd spatial sizes (exact symmetry)")
        bias = None
        if self.bias is not None:
            bias = self.bias.repeat(self.out_size)  # component-major: channel j * F + f is field f's
        p = self.kernel_size // 2
        w = self.filter(channels_last=_is_channels_last(x))
        if self.padding == "replicate" and p:
            return F.conv2d(replicate_pad(x, p), w, bias, stride=self.stride)
        return F.conv2d(x, w, bias, stride=self.stride, padding=p)

    def extra_repr(self) -> str:
        return (
            f"C{self.n}: {self.in_fields}x{self.in_kind} -> {self.out_fields}x{self.out_kind}, "
            f"k={self.kernel_size}, stride={self.stride}, padding={self.padding}, basis={self.basis.shape[0]}"
        )


def cat_fields(tensors: list[torch.Tensor] | tuple[torch.Tensor, ...], size: int) -> torch.Tensor:
    """The fields of several tensors of one kind as one tensor: (B, F_t * size, H, W) each ->
    (B, sum F_t * size, H, W), in the component-major channel order (the module docstring), the
    first tensor's fields first. ``size`` = ``field_size(kind, n)``; for size 1 this is
    ``torch.cat(tensors, 1)``. Channels-last inputs give a channels-last result."""
    if size == 1:
        return torch.cat(tuple(tensors), 1)
    for t in tensors:
        if t.dim() != 4 or t.shape[1] % size:
            raise ValueError(f"expected (B, fields * {size}, H, W) tensors, got {tuple(t.shape)}")
    if all(_is_channels_last(t) for t in tensors):  # (B, H, W, size, F_t), joined along F
        parts = [t.permute(0, 2, 3, 1).unflatten(-1, (size, -1)) for t in tensors]
        return torch.cat(parts, -1).flatten(-2).permute(0, 3, 1, 2)
    parts = [t.reshape(t.shape[0], size, -1, *t.shape[-2:]) for t in tensors]
    return torch.cat(parts, 2).flatten(1, 2)


def _is_channels_last(x: torch.Tensor) -> bool:
    """x is a (B, C, H, W) map in channels-last memory (and C > 1, where both layouts coincide)."""
    return x.dim() == 4 and x.shape[1] > 1 and not x.is_contiguous() and x.is_contiguous(memory_format=torch.channels_last)


class ResidualBlock(nn.Module):
    """relu(conv2(relu(conv1(x))) + skip(x)), all fields of one ``kind``.

    ``forward(x, relu=False)`` returns the sum before its last ReLU, conv2(...) + skip(x).

    x (B, in_fields * |kind|, H, W) -> (B, out_fields * |kind|, H, W). ``skip`` is the
    identity when in_fields == out_fields, else an equivariant 1x1 conv. ReLU acts
    pointwise on channels, which commutes with the channel permutations of regular and
    quotient fields, hence is equivariant.
    """

    def __init__(
        self, n: int, in_fields: int, out_fields: int, kind: str = REGULAR, kernel_size: int = 3, padding: str = "zeros"
    ):
        super().__init__()
        self.conv1 = EquivariantConv(n, kind, in_fields, kind, out_fields, kernel_size, padding=padding)
        self.conv2 = EquivariantConv(n, kind, out_fields, kind, out_fields, kernel_size, padding=padding)
        self.skip = (
            nn.Identity()
            if in_fields == out_fields
            else EquivariantConv(n, kind, in_fields, kind, out_fields, 1, padding=padding)
        )

    def forward(self, x: torch.Tensor, relu: bool = True) -> torch.Tensor:
        y = self.conv2(F.relu(self.conv1(x))) + self.skip(x)
        return F.relu(y) if relu else y


class _ReplicatePad(torch.autograd.Function):
    """``F.pad(x, (p,) * 4, mode="replicate")`` with a backward that sums the border into the edge.

    Used for bfloat16 and float16 maps only: torch's own backward (``replication_pad2d_backward``)
    took 45 ms for a (1, 288, 320, 160) bfloat16 map, and the default f_p forward + backward under
    bf16 autocast went from 2.10 to 1.91 s with this one; for float32 torch's is the faster (that
    f_p: 3.15 s against 3.39 s; docs/SPEED.md). The gradients are summed in float32 and rounded
    once, as torch's kernel does; only the edge pixels are cast (``_fold_border_half``: that map's
    forward + backward, channels-last, 58 -> 5.4 ms against casting the whole gradient).
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor, p: int) -> torch.Tensor:
        ctx.p = p
        return _pad_replicate(x, p)

    @staticmethod
    def backward(ctx, g: torch.Tensor):
        p = ctx.p
        if g.dtype in (torch.float32, torch.float64):
            return _fold_border(g, p), None
        if g.shape[-2] < 2 * p + 2 or g.shape[-1] < 2 * p + 2:  # a 1-pixel axis: its two edges coincide
            return _fold_border(g.float(), p).to(g.dtype), None
        return _fold_border_half(g, p), None


def _fold_border(g: torch.Tensor, p: int) -> torch.Tensor:
    """The adjoint of replicate padding: (.., H + 2p, W + 2p) -> (.., H, W), each border pixel's
    gradient added to the edge pixel it repeats, in g's dtype."""
    gx = g[..., p:-p, p:-p].clone()  # (.., H, W): each input pixel's own copy
    gx[..., 0, :] += g[..., :p, p:-p].sum(-2)  # the rows above repeat row 0, those below row H-1
    gx[..., -1, :] += g[..., -p:, p:-p].sum(-2)
    gx[..., :, 0] += g[..., p:-p, :p].sum(-1)  # the columns left and right, rows 0..H-1
    gx[..., :, -1] += g[..., p:-p, -p:].sum(-1)
    gx[..., 0, 0] += g[..., :p, :p].sum((-2, -1))  # the four corner blocks repeat the corners
    gx[..., 0, -1] += g[..., :p, -p:].sum((-2, -1))
    gx[..., -1, 0] += g[..., -p:, :p].sum((-2, -1))
    gx[..., -1, -1] += g[..., -p:, -p:].sum((-2, -1))
    return gx


def _fold_border_half(g: torch.Tensor, p: int) -> torch.Tensor:
    """``_fold_border`` of a half-precision g with H, W >= 2: the interior is copied in g's dtype and
    only the edge pixels are summed in float32 and rounded once (as torch's kernel does), so the
    map is never cast as a whole (a (1, 288, 322, 162) bfloat16 gradient: 2 casts of 15 M values)."""
    gx = g[..., p:-p, p:-p].clone()
    above, below = g[..., :p, p:-p].float().sum(-2), g[..., -p:, p:-p].float().sum(-2)  # (.., W)
    left, right = g[..., p:-p, :p].float().sum(-1), g[..., p:-p, -p:].float().sum(-1)  # (.., H)
    ends = (slice(0, p), slice(-p, None))  # the border rows (cols) before and after the map
    corners = {}  # own + (rows beside + cols beside) + the corner block, symmetric in rows and cols
    for i, rows, edge_row in ((0, ends[0], above), (-1, ends[1], below)):
        for j, cols, edge_col in ((0, ends[0], left), (-1, ends[1], right)):
            block = g[..., rows, cols].float().sum((-2, -1))
            corners[i, j] = gx[..., i, j].float() + (edge_row[..., j] + edge_col[..., i]) + block
    gx[..., 0, 1:-1] = gx[..., 0, 1:-1].float() + above[..., 1:-1]
    gx[..., -1, 1:-1] = gx[..., -1, 1:-1].float() + below[..., 1:-1]
    gx[..., 1:-1, 0] = gx[..., 1:-1, 0].float() + left[..., 1:-1]
    gx[..., 1:-1, -1] = gx[..., 1:-1, -1].float() + right[..., 1:-1]
    for (i, j), c in corners.items():
        gx[..., i, j] = c
    return gx


def _pad_replicate(x: torch.Tensor, p: int) -> torch.Tensor:
    # Autocast lists replicate padding among the float32 ops: a bfloat16 map would come back as
    # float32 and be cast back by the next conv, two copies per conv. Padding is exact in any
    # dtype, so it runs outside autocast, in the dtype it is given.
    if torch.is_autocast_enabled(x.device.type):
        with torch.autocast(x.device.type, enabled=False):
            return F.pad(x, (p, p, p, p), mode="replicate")
    return F.pad(x, (p, p, p, p), mode="replicate")


def replicate_pad(x: torch.Tensor, p: int) -> torch.Tensor:
    """(B, C, H, W) -> (B, C, H + 2p, W + 2p), the edge pixels repeated p times (``F.pad``'s
    "replicate"), in x's dtype under autocast too; half-precision maps get a faster backward
    (``_ReplicatePad``). p = 0 returns x."""
    if p == 0:
        return x
    if p < 0:
        raise ValueError(f"padding must be >= 0, got {p}")
    if x.dtype in (torch.bfloat16, torch.float16) and torch.is_grad_enabled() and x.requires_grad:
        return _ReplicatePad.apply(x, p)
    return _pad_replicate(x, p)


def _pool_axis(size: int) -> tuple[int, int]:
    # even: 2-wide windows tile the axis, and a rotation maps that tiling to itself;
    # odd (2m+1): 3-wide windows at the even positions 0, 2, ..., 2m, a set a rotation
    # (i -> 2m - i) maps to itself. Both give exact rotation equivariance.
    return (2, 0) if size % 2 == 0 else (3, 1)


def max_pool(x: torch.Tensor) -> torch.Tensor:
    """Equivariant 2x max-pooling, (B, C, H, W) -> (B, C, ceil(H/2), ceil(W/2)).

    Pointwise over channels (so valid for any field kind). Even axes: window 2, stride 2;
    odd axes 2m+1: window 3, stride 2, padding 1 -> m+1 (see ``_pool_axis``).
    """
    (kh, ph), (kw, pw) = _pool_axis(x.shape[-2]), _pool_axis(x.shape[-1])
    return F.max_pool2d(x, kernel_size=(kh, kw), stride=2, padding=(ph, pw))


def _upsample_axis_mode(coarse: int, fine: int) -> bool:
    """align_corners flag that inverts ``max_pool``'s geometry on one axis."""
    if fine == 2 * coarse:
        return False  # coarse pixel i covers fine pixels 2i, 2i+1 (pixel-centre geometry)
    if fine == 2 * coarse - 1:
        return True  # coarse pixel i sits on fine pixel 2i (end points coincide)
    raise ValueError(f"cannot upsample {coarse} -> {fine}; expected 2*{coarse} or 2*{coarse}-1")


def upsample(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear 2x upsampling to ``size`` (the size before the matching ``max_pool``).

    (B, C, h, w) -> (B, C, *size). Bilinear interpolation commutes with 90-degree grid
    rotations and is pointwise over channels, so it is equivariant for every field kind.
    """
    ah = _upsample_axis_mode(x.shape[-2], size[0])
    aw = _upsample_axis_mode(x.shape[-1], size[1])
    if ah == aw:
        if torch.is_grad_enabled() and x.requires_grad and _is_channels_last(x):
            return _UpsampleChannelsLast.apply(x, tuple(size), ah)
        return F.interpolate(x, size=tuple(size), mode="bilinear", align_corners=ah)
    # mixed parity: bilinear is separable, do the axes one after the other
    b, c, h, w = x.shape
    x = F.interpolate(x.reshape(b, c * h, w), size=size[1], mode="linear", align_corners=aw)
    x = x.reshape(b, c, h, size[1]).transpose(-1, -2).reshape(b, c * size[1], h)
    x = F.interpolate(x, size=size[0], mode="linear", align_corners=ah)
    return x.reshape(b, c, size[1], size[0]).transpose(-1, -2).contiguous()


class _UpsampleChannelsLast(torch.autograd.Function):
    """``F.interpolate(x, size, mode="bilinear")`` of a channels-last map, whose backward gets its
    gradient in channels-last memory.

    In a U-Net the upsampled map is concatenated with a skip, so its gradient arrives as a channel
    slice of the concatenation's (contiguous in no layout); torch's backward makes it contiguous in
    the standard layout and then runs its standard-layout kernel. For a (1, 192, 160, 80) bfloat16
    map that backward takes 22.5 ms against 5.2 ms channels-last (2 threads). The values are
    torch's own kernel's, in either layout.
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor, size: tuple[int, int], align_corners: bool) -> torch.Tensor:
        ctx.in_size, ctx.size, ctx.align_corners = tuple(x.shape), size, align_corners
        return F.interpolate(x, size=size, mode="bilinear", align_corners=align_corners)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, g: torch.Tensor):
        g = g.contiguous(memory_format=torch.channels_last)
        gx = torch.ops.aten.upsample_bilinear2d_backward(g, list(ctx.size), list(ctx.in_size), ctx.align_corners)
        return gx, None, None


def learnable_state_dict(module: nn.Module) -> dict[str, torch.Tensor]:
    """Only the learnable parameters, detached (what a checkpoint needs).

    ``module.state_dict()`` is already this small for the modules of this package
    (bases are non-persistent); this helper also drops any persistent buffers.
    """
    return {name: p.detach() for name, p in module.named_parameters()}


def count_parameters(module: nn.Module) -> int:
    """Number of learnable scalars."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
