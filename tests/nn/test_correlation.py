"""FFT correlation (the place step) against the direct conv2d reference."""

import torch

import pytest
import torch.nn.functional as F

from etn.nn.correlation import correlate, correlate_bordered, correlate_direct, fast_fft_length


def _inputs(b=2, c=3, hp=20, wp=14, r=5, h=7, w=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    f = torch.randn(b, c, hp, wp, generator=g, dtype=torch.float64)
    k = torch.randn(b, r, c, h, w, generator=g, dtype=torch.float64)
    return f, k


def test_fft_matches_direct():
    f, k = _inputs()
    out = correlate(f, k)
    assert out.shape == (2, 5, 14, 10)
    torch.testing.assert_close(out, correlate_direct(f, k), rtol=1e-9, atol=1e-9)


def test_fft_matches_direct_odd_square_kernel_like_place():
    # the place geometry: an (H + 2r) map and a (2r + 1) kernel give exactly H x W
    f, k = _inputs(b=1, c=2, hp=16 + 8, wp=12 + 8, r=4, h=9, w=9, seed=1)
    out = correlate(f, k)
    assert out.shape == (1, 4, 16, 12)
    torch.testing.assert_close(out, correlate_direct(f, k), rtol=1e-9, atol=1e-9)


def test_definition_single_entry():
    f, k = _inputs(b=1, c=2, hp=9, wp=8, r=1, h=3, w=4, seed=2)
    out = correlate(f, k)
    i, j = 4, 3
    expect = (f[0, :, i : i + 3, j : j + 4] * k[0, 0]).sum()
    torch.testing.assert_close(out[0, 0, i, j], expect)


def test_gradients_match_direct():
    f, k = _inputs(seed=3)
    w = torch.randn(2, 5, 14, 10, dtype=torch.float64)
    grads = []
    for fn in (correlate, correlate_direct):
        fa, ka = f.clone().requires_grad_(), k.clone().requires_grad_()
        (fn(fa, ka) * w).sum().backward()
        grads.append((fa.grad, ka.grad))
    torch.testing.assert_close(grads[0][0], grads[1][0], rtol=1e-9, atol=1e-9)
    torch.testing.assert_close(grads[0][1], grads[1][1], rtol=1e-9, atol=1e-9)


def test_per_sample_kernels_and_negative_control():
    f, k = _inputs(seed=4)
    out = correlate(f, k)
    for b in range(2):
        torch.testing.assert_close(out[b : b + 1], correlate_direct(f[b : b + 1], k[b : b + 1]))
    # negative control: a convolution (flipped kernel) is not the correlation
    flipped = correlate_direct(f, k.flip(-1, -2))
    assert (flipped - out).abs().max() > 1e-2
    # and swapping the samples' kernels changes the result
    assert (correlate(f, k.flip(0)) - out).abs().max() > 1e-2


@pytest.mark.parametrize("hs,ws,border,h,w", [(20, 14, 4, 9, 9), (16, 12, 3, 7, 5), (11, 13, 0, 3, 3), (9, 8, 5, 11, 11), (10, 9, 4, 3, 3)])
def test_bordered_equals_the_correlation_of_the_zero_padded_map(hs, ws, border, h, w):
    g = torch.Generator().manual_seed(hs * ws + border)
    f = torch.randn(2, 3, hs, ws, generator=g, dtype=torch.float64, requires_grad=True)
    k = torch.randn(2, 4, 3, h, w, generator=g, dtype=torch.float64, requires_grad=True)
    padded = correlate_direct(F.pad(f, (border,) * 4), k)
    out = correlate_bordered(f, k, border)
    assert out.shape == padded.shape
    torch.testing.assert_close(out, padded, rtol=1e-9, atol=1e-9)
    weights = torch.randn(out.shape, generator=g, dtype=torch.float64)
    grads = [torch.autograd.grad((y * weights).sum(), (f, k)) for y in (out, padded)]
    for a, b in zip(*grads):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)


def test_bordered_place_geometry_uses_short_ffts_and_a_shorter_length_breaks_it():
    # a 320x160 map, border 32, a 65x65 kernel: FFTs of 360x192 (>= 352 and >= 192), not 384x224
    assert (fast_fft_length(320 + 32), fast_fft_length(160 + 32)) == (360, 192)
    assert [fast_fft_length(n) for n in (1, 7, 11, 97, 224)] == [1, 8, 12, 100, 225]
    # negative control: without the border's room the wrapped terms are not zeros
    f, k = _inputs(b=1, c=2, hp=16, wp=12, r=2, h=9, w=9, seed=5)
    good = correlate_bordered(f, k, 4)
    wrapped = torch.fft.irfft2(torch.einsum("bchw,brchw->brhw", torch.fft.rfft2(f, s=(16, 12)),
                                            torch.fft.rfft2(k, s=(16, 12)).conj()), s=(16, 12))
    assert (torch.roll(wrapped, (4, 4), (-2, -1)) - good).abs().max() > 1e-2


def test_bordered_refuses_a_negative_border_and_too_large_kernels():
    f, k = _inputs(b=1, c=2, hp=6, wp=6, r=1, h=9, w=9)
    with pytest.raises(ValueError, match="larger than the features"):
        correlate_bordered(f, k, 1)
    with pytest.raises(ValueError, match="border must be >= 0"):
        correlate_bordered(f, k, -1)


@pytest.mark.parametrize("bordered", [True, False])
def test_half_turns_equal_the_plain_correlation_with_gradients(bordered):
    """Kernels from lift (the second half the first turned by 180 degrees): half_turns gives
    the plain correlation and the same gradients; kernels without that relation do not."""
    from etn.nn.rotate import lift

    g = torch.Generator().manual_seed(3)
    f = torch.randn(2, 3, 18, 14, generator=g, dtype=torch.float64, requires_grad=True)
    k0 = torch.randn(2, 3, 7, 7, generator=g, dtype=torch.float64, requires_grad=True)
    k = lift(k0, 8)
    run = (lambda kk, ht: correlate_bordered(f, kk, 3, half_turns=ht)) if bordered else (
        lambda kk, ht: correlate(f, kk, half_turns=ht))
    plain, halved = run(k, False), run(k, True)
    torch.testing.assert_close(halved, plain, rtol=1e-10, atol=1e-10)
    w = torch.randn(plain.shape, generator=g, dtype=torch.float64)
    grads_plain = torch.autograd.grad((plain * w).sum(), (f, k0), retain_graph=True)
    grads_halved = torch.autograd.grad((halved * w).sum(), (f, k0))
    for a, b in zip(grads_halved, grads_plain):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-10)
    unrelated = torch.randn(k.shape, generator=g, dtype=torch.float64)
    assert (run(unrelated, True) - run(unrelated, False)).abs().max() > 1e-2  # the contract matters
    with pytest.raises(ValueError, match="even number of kernels"):
        run(k[:, :7], True)
