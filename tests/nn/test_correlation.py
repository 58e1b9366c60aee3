"""FFT correlation (the place step) against the direct conv2d reference."""

import torch

from etn.nn.correlation import correlate, correlate_direct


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
