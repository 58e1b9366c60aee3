"""Steerable convs, pooling and upsampling: exact rotation equivariance on the pixel grid."""

import math

import pytest
import torch

from etn.nn.equivariant import (
    PADDINGS,
    QUOTIENT,
    REGULAR,
    TRIVIAL,
    EquivariantConv,
    ResidualBlock,
    cat_fields,
    field_size,
    learnable_state_dict,
    max_pool,
    upsample,
)


def rot(x, k=1):
    return torch.rot90(x, k, dims=(-2, -1))


def field_roll(y, kind, n, fields, steps):
    """Apply rho(g^steps) channel-wise: roll every field of a regular/quotient tensor (channels
    component-major: (size, fields))."""
    if kind == TRIVIAL:
        return y
    s = field_size(kind, n)
    b, _, h, w = y.shape
    return torch.roll(y.reshape(b, s, fields, h, w), steps, dims=1).reshape(b, fields * s, h, w)


CASES = [
    # n, in kind, out kind, kernel, rotation (quarter turns), group steps per rotation
    (4, TRIVIAL, REGULAR, 3, 1, 1),
    (4, REGULAR, REGULAR, 3, 1, 1),
    (4, REGULAR, TRIVIAL, 3, 1, 1),
    (8, REGULAR, REGULAR, 5, 1, 2),
    (6, REGULAR, REGULAR, 3, 2, 3),
    (6, REGULAR, REGULAR, 1, 2, 3),
    (36, TRIVIAL, QUOTIENT, 5, 1, 9),
    (36, QUOTIENT, QUOTIENT, 3, 1, 9),
    (8, REGULAR, QUOTIENT, 3, 1, 2),
    (36, QUOTIENT, QUOTIENT, 3, 1, 9),
]


@pytest.mark.parametrize("padding", PADDINGS)
@pytest.mark.parametrize("n,ki,ko,k,quarters,steps", CASES)
def test_conv_equivariance(n, ki, ko, k, quarters, steps, padding):
    torch.manual_seed(0)
    conv = EquivariantConv(n, ki, 2, ko, 3, k, padding=padding).double()
    with torch.no_grad():
        conv.bias.normal_()
    x = torch.randn(2, conv.in_channels, 11, 10, dtype=torch.float64)
    gx = field_roll(rot(x, quarters), ki, n, 2, steps)
    expect = field_roll(rot(conv(x), quarters), ko, n, 3, steps)
    torch.testing.assert_close(conv(gx), expect, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("padding", PADDINGS)
def test_strided_conv_on_odd_sizes(padding):
    conv = EquivariantConv(4, TRIVIAL, 1, REGULAR, 2, 3, stride=2, padding=padding).double()
    x = torch.randn(1, 1, 17, 17, dtype=torch.float64)
    y = conv(x)
    assert y.shape[-2:] == (9, 9)
    torch.testing.assert_close(conv(rot(x)), field_roll(rot(y), REGULAR, 4, 2, 1))
    with pytest.raises(ValueError):
        conv(torch.randn(1, 1, 16, 16))


def test_replicate_padding_shows_no_border_and_zeros_do():
    # A flat input (an empty table) through a replicate-padded conv is flat everywhere, border
    # included; with zeros the border pixels differ from the interior (the step the one-demo pick
    # net learned to find). A bad padding name is one ValueError.
    torch.manual_seed(0)
    x = torch.full((1, 2, 9, 12), -0.56, dtype=torch.float64)
    flat = EquivariantConv(4, TRIVIAL, 2, REGULAR, 3, 3, padding="replicate").double()(x)
    torch.testing.assert_close(flat, flat[..., 4:5, 5:6].expand_as(flat), rtol=0, atol=1e-12)
    zeros = EquivariantConv(4, TRIVIAL, 2, REGULAR, 3, 3, padding="zeros").double()(x)
    assert (zeros[..., 0, :] - zeros[..., 4, :]).abs().max() > 1e-3
    torch.testing.assert_close(zeros[..., 1:-1, 1:-1], zeros[..., 4:5, 5:6].expand(1, 12, 7, 10))
    with pytest.raises(ValueError, match="padding must be one of"):
        EquivariantConv(4, TRIVIAL, 1, REGULAR, 1, 3, padding="reflect")


def test_regular_roll_direction_negative_control():
    conv = EquivariantConv(4, TRIVIAL, 1, REGULAR, 2, 3).double()
    x = torch.randn(1, 1, 9, 9, dtype=torch.float64)
    wrong = field_roll(rot(conv(x)), REGULAR, 4, 2, -1)
    assert (conv(rot(x)) - wrong).abs().max() > 1e-3


def test_unconstrained_conv_is_not_equivariant():
    # negative control for the check itself: a plain conv with the same shapes fails it
    torch.manual_seed(0)
    plain = torch.nn.Conv2d(1, 4, 3, padding=1).double()
    x = torch.randn(1, 1, 9, 9, dtype=torch.float64)
    assert (plain(rot(x)) - field_roll(rot(plain(x)), REGULAR, 4, 1, 1)).abs().max() > 1e-3


def test_c6_is_not_exact_for_90_degrees():
    conv = EquivariantConv(6, TRIVIAL, 1, REGULAR, 1, 3).double()
    x = torch.randn(1, 1, 9, 9, dtype=torch.float64)
    errs = [(conv(rot(x)) - field_roll(rot(conv(x)), REGULAR, 6, 1, s)).abs().max() for s in range(6)]
    assert min(errs) > 1e-3


def test_residual_block_and_pool_upsample_equivariance():
    torch.manual_seed(1)
    block = ResidualBlock(4, 2, 3).double()
    for size in (16, 17):
        x = torch.randn(1, 8, size, size, dtype=torch.float64)
        y = block(x)
        torch.testing.assert_close(block(field_roll(rot(x), REGULAR, 4, 2, 1)), field_roll(rot(y), REGULAR, 4, 3, 1))
        p = max_pool(x)
        assert p.shape[-1] == (size + 1) // 2
        torch.testing.assert_close(max_pool(rot(x)), rot(p))
        u = upsample(p, (size, size))
        assert u.shape[-2:] == (size, size)
        torch.testing.assert_close(upsample(rot(p), (size, size)), rot(u))
    # mixed parity
    x = torch.randn(1, 2, 17, 16, dtype=torch.float64)
    p = max_pool(x)
    assert p.shape[-2:] == (9, 8)
    torch.testing.assert_close(max_pool(rot(x, 2)), rot(p, 2))
    torch.testing.assert_close(upsample(rot(p, 2), (17, 16)), rot(upsample(p, (17, 16)), 2))


def test_matches_e2cnn_filter_and_init():
    from e2cnn import gspaces
    from e2cnn import nn as enn
    from e2cnn.nn.init import _generalized_he_init_variances

    from etn.nn.equivariant import _block_basis

    g = gspaces.Rot2dOnR2(6)
    ref = enn.R2Conv(enn.FieldType(g, [g.regular_repr] * 3), enn.FieldType(g, [g.regular_repr] * 2), 3, padding=1)
    mine = EquivariantConv(6, REGULAR, 3, REGULAR, 2, 3)
    with torch.no_grad():
        mine.weight.copy_(ref.weights.view(2, 3, -1))
    # e2cnn orders channels field-major (field * 6 + component); ours are component-major
    theirs = ref.expand_parameters()[0].reshape(2, 6, 3, 6, 3, 3).permute(1, 0, 3, 2, 4, 5).reshape(12, 18, 3, 3)
    torch.testing.assert_close(mine.filter(), theirs, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(mine.filter(channels_last=True), theirs, rtol=1e-5, atol=1e-6)
    _, he = _block_basis(6, REGULAR, REGULAR, 3)
    torch.testing.assert_close(_generalized_he_init_variances(ref.basisexpansion).view(2, 3, -1), (he / math.sqrt(3)).expand(2, 3, -1))


def test_init_not_zero_and_small_state_dict():
    a = EquivariantConv(6, REGULAR, 4, REGULAR, 4, 3)
    b = EquivariantConv(6, REGULAR, 2, REGULAR, 5, 3)
    assert a.weight.abs().min() > 0 and 0.02 < a.weight.std() < 1.0
    # the basis is one shared constant, not saved
    assert a.basis.data_ptr() == b.basis.data_ptr()
    assert set(a.state_dict()) == {"weight", "bias"}
    assert set(learnable_state_dict(a)) == {"weight", "bias"}
    fresh = EquivariantConv(6, REGULAR, 4, REGULAR, 4, 3)
    fresh.load_state_dict(a.state_dict())
    x = torch.randn(1, 24, 8, 8)
    torch.testing.assert_close(fresh(x), a(x))


def test_filter_is_reused_outside_autograd_until_the_weights_change():
    conv = EquivariantConv(4, REGULAR, 2, REGULAR, 3, kernel_size=3)
    with torch.no_grad():
        first = conv.filter()
        assert conv.filter() is first  # kept between calls (the policy's act)
    opt = torch.optim.Adam(conv.parameters(), lr=0.1)
    conv(torch.randn(1, 8, 9, 9)).sum().backward()  # with autograd: a fresh, differentiable filter
    assert conv.weight.grad is not None and conv.weight.grad.abs().sum() > 0
    opt.step()
    with torch.no_grad():
        after = conv.filter()
        assert after is not first and not torch.equal(after, first)
        torch.testing.assert_close(after, conv._expand())
        conv.load_state_dict({k: v * 2 for k, v in conv.state_dict().items()})
        torch.testing.assert_close(conv.filter(), conv._expand())


@pytest.mark.parametrize("shape,p", [((2, 3, 7, 5), 1), ((1, 4, 6, 9), 2), ((1, 2, 1, 4), 1), ((1, 2, 3, 1), 2)])
def test_replicate_pad_and_its_half_precision_gradient_are_torchs(shape, p):
    from etn.nn.equivariant import _ReplicatePad, replicate_pad

    torch.manual_seed(0)
    x = torch.randn(*shape, dtype=torch.float64, requires_grad=True)
    g = torch.randn(shape[0], shape[1], shape[2] + 2 * p, shape[3] + 2 * p, dtype=torch.float64)
    ref = torch.nn.functional.pad(x, (p, p, p, p), mode="replicate")
    assert torch.equal(replicate_pad(x, p), ref)
    ours = _ReplicatePad.apply(x, p)  # its border fold, in float64 (half precision: the test below)
    assert torch.equal(ours, ref)
    (a,) = torch.autograd.grad(ours, x, g)
    (b,) = torch.autograd.grad(ref, x, g)
    assert torch.allclose(a, b, rtol=0, atol=1e-12), (a - b).abs().max()
    assert torch.autograd.gradcheck(lambda t: _ReplicatePad.apply(t, p), (x,))


def test_replicate_pad_keeps_bfloat16_under_autocast():
    from etn.nn.equivariant import replicate_pad

    x = torch.randn(1, 3, 8, 6).bfloat16().requires_grad_()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        y = replicate_pad(x, 1)
        assert y.dtype == torch.bfloat16  # torch's F.pad would return float32 here
    g = torch.randn(1, 3, 10, 8).bfloat16()
    (a,) = torch.autograd.grad(y, x, g)
    (b,) = torch.autograd.grad(torch.nn.functional.pad(x.float(), (1, 1, 1, 1), mode="replicate"), x, g.float())
    assert a.dtype == torch.bfloat16 and torch.equal(a, b.bfloat16())  # summed in float32, rounded once


CL = torch.channels_last


@pytest.mark.parametrize("dtype", [torch.bfloat16, torch.float16])
@pytest.mark.parametrize("shape,p", [((1, 24, 12, 10), 1), ((2, 3, 2, 7), 2), ((1, 5, 9, 2), 1), ((1, 4, 1, 6), 1)])
def test_half_precision_pad_gradient_is_torchs_float32_sum_rounded_once(dtype, shape, p):
    """The half-precision backward sums only the edges in float32; each gradient equals torch's
    float32 backward rounded once, in both memory layouts (1-pixel axes take the plain path)."""
    from etn.nn.equivariant import replicate_pad

    torch.manual_seed(1)
    b, c, h, w = shape
    for layout in (torch.contiguous_format, CL):
        x = torch.randn(*shape).to(dtype).contiguous(memory_format=layout).requires_grad_()
        g = torch.randn(b, c, h + 2 * p, w + 2 * p).to(dtype).contiguous(memory_format=layout)
        (ours,) = torch.autograd.grad(replicate_pad(x, p), x, g)
        xf = x.detach().float().requires_grad_()
        (want,) = torch.autograd.grad(torch.nn.functional.pad(xf, (p,) * 4, mode="replicate"), xf, g.float())
        assert ours.dtype == dtype and torch.equal(ours, want.to(dtype)), (ours.float() - want).abs().max()


def test_channels_last_filter_has_the_same_values_and_the_convolution_the_same_output():
    torch.manual_seed(0)
    conv = EquivariantConv(4, REGULAR, 3, REGULAR, 5, 3, padding="replicate")
    plain, last = conv.filter(), conv.filter(channels_last=True)
    # two products of the same values, summed in another order
    torch.testing.assert_close(last, plain, rtol=1e-6, atol=1e-7)
    assert last.is_contiguous(memory_format=CL) and not last.is_contiguous()
    x = torch.randn(2, 12, 16, 10)
    y_plain = conv(x)
    y_last = conv(x.contiguous(memory_format=CL))  # takes the channels-last filter
    torch.testing.assert_close(y_last, y_plain, rtol=1e-5, atol=1e-5)
    (gw_last,) = torch.autograd.grad(y_last.square().sum(), conv.weight)
    (gw_plain,) = torch.autograd.grad(y_plain.square().sum(), conv.weight)
    torch.testing.assert_close(gw_last, gw_plain, rtol=1e-4, atol=1e-4)
    with torch.no_grad():  # the kept filter is per layout, and per autocast dtype (the expansion runs under it)
        assert conv.filter(channels_last=True).is_contiguous(memory_format=CL)
        assert conv.filter().is_contiguous()
        with torch.autocast("cpu", dtype=torch.bfloat16):
            assert conv.filter().dtype == torch.bfloat16
            assert conv(x).shape == y_plain.shape
        assert conv.filter().dtype == torch.float32
        torch.testing.assert_close(conv(x), y_plain)  # acting in fp32 after bf16 is not handed the bf16 filter


@pytest.mark.parametrize("coarse,fine", [((10, 6), (20, 12)), ((9, 9), (17, 17))])
def test_channels_last_upsample_gradient_is_torchs(coarse, fine):
    """A channels-last map's upsampling takes its gradient channels-last; values and gradients are
    torch's own bilinear kernel's, also for a gradient that is a channel slice (a U-Net's skip cat)."""
    torch.manual_seed(0)
    for dtype in (torch.float64, torch.bfloat16):
        x = torch.randn(2, 6, *coarse, dtype=dtype).contiguous(memory_format=CL).requires_grad_()
        y = upsample(x, fine)
        g = torch.randn(2, 14, *fine, dtype=dtype).contiguous(memory_format=CL)[:, 3:9]
        (ours,) = torch.autograd.grad(y, x, g)
        xp = x.detach().contiguous().requires_grad_()
        ref = torch.nn.functional.interpolate(xp, size=fine, mode="bilinear", align_corners=fine[0] % 2 == 1)
        (want,) = torch.autograd.grad(ref, xp, g.contiguous())
        assert torch.equal(y, ref) and torch.equal(ours, want)
        assert ours.is_contiguous(memory_format=CL)


@pytest.mark.parametrize("ki,ko,k", [(REGULAR, REGULAR, 3), (TRIVIAL, REGULAR, 5), (REGULAR, TRIVIAL, 3), (QUOTIENT, QUOTIENT, 1)])
def test_channels_last_expansion_gradient_is_exact(ki, ko, k):
    """The channels-last filter's hand-written backward (one product per output component) is
    the expansion's adjoint: gradcheck in float64."""
    from etn.nn.equivariant import _ExpandChannelsLast

    conv = EquivariantConv(8, ki, 3, ko, 2, k).double()
    rows = conv.basis_rows.double()
    assert torch.autograd.gradcheck(lambda w: _ExpandChannelsLast.apply(w, rows, k), (conv.weight,))


def test_bf16_channels_last_expansion_gradient_is_close_to_float32():
    """Under bf16 autocast the gradient of the coefficients sums one product per output component
    in bfloat16: it stays within bf16's rounding of the float32 gradient."""
    torch.manual_seed(0)
    conv = EquivariantConv(6, REGULAR, 16, REGULAR, 16, 3)
    x = torch.randn(1, 96, 24, 20).contiguous(memory_format=CL)
    (want,) = torch.autograd.grad(conv(x).square().sum(), conv.weight)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        y = conv(x)
    (got,) = torch.autograd.grad(y.float().square().sum(), conv.weight)
    assert got.dtype == torch.float32
    err = float((got - want).norm() / want.norm())
    assert err < 2e-2, err


def test_cat_fields_joins_fields_in_component_major_order():
    torch.manual_seed(0)
    n = 4
    a, b = torch.randn(2, 2 * n, 6, 5), torch.randn(2, 3 * n, 6, 5)
    joined = cat_fields((a, b), n)
    assert joined.shape == (2, 5 * n, 6, 5)
    # component j of field f: channel j * F + f; a's 2 fields first, then b's 3
    torch.testing.assert_close(joined.view(2, n, 5, 6, 5)[:, :, :2], a.view(2, n, 2, 6, 5), rtol=0, atol=0)
    torch.testing.assert_close(joined.view(2, n, 5, 6, 5)[:, :, 2:], b.view(2, n, 3, 6, 5), rtol=0, atol=0)
    # the join commutes with the group action: roll each part's fields = roll the joined fields
    rolled = cat_fields((field_roll(a, REGULAR, n, 2, 1), field_roll(b, REGULAR, n, 3, 1)), n)
    torch.testing.assert_close(rolled, field_roll(joined, REGULAR, n, 5, 1), rtol=0, atol=0)
    last = cat_fields((a.contiguous(memory_format=CL), b.contiguous(memory_format=CL)), n)
    assert last.is_contiguous(memory_format=CL) and torch.equal(last, joined)
    assert torch.equal(cat_fields((a, b), 1), torch.cat((a, b), 1))
    with pytest.raises(ValueError, match="fields \\* 3"):
        cat_fields((a, torch.randn(2, 5, 6, 5)), 3)
