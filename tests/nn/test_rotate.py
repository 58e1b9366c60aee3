"""rotate() against rot90 and the lifting operator R_n."""

import math

import pytest
import torch

from etn.nn.rotate import lift, rotate


@pytest.mark.parametrize("size", [8, 9])
@pytest.mark.parametrize("k", [0, 1, 2, 3, -1])
def test_quarter_turns_equal_rot90(size, k):
    x = torch.randn(2, 3, size, size)
    torch.testing.assert_close(rotate(x, k * math.pi / 2), torch.rot90(x, k, dims=(-2, -1)), rtol=0, atol=1e-6)


def test_batched_angles_and_float32_angles():
    x = torch.randn(3, 2, 9, 9)
    angles = torch.tensor([math.pi / 2, -math.pi / 2, math.pi], dtype=torch.float32)
    expect = torch.stack([torch.rot90(x[i], k, dims=(-2, -1)) for i, k in enumerate((1, -1, 2))])
    torch.testing.assert_close(rotate(x, angles), expect, rtol=0, atol=1e-6)
    # general angles: the batched call equals per-sample calls
    a = torch.tensor([0.3, 1.1, -2.0], dtype=torch.float64)
    out = rotate(x, a)
    for i in range(3):
        torch.testing.assert_close(out[i : i + 1], rotate(x[i : i + 1], float(a[i])), rtol=1e-6, atol=1e-6)


def test_direction_is_counter_clockwise_as_displayed():
    x = torch.zeros(1, 1, 9, 9)
    x[0, 0, 4, 8] = 1.0  # right of centre
    y = rotate(x, math.pi / 2)
    assert y[0, 0, 0, 4] == 1.0  # CCW as displayed: right -> top
    # negative control: the clockwise rotation is something else
    assert (rotate(x, math.pi / 2) - torch.rot90(x, -1, dims=(-2, -1))).abs().max() > 0.5
    # small angles rotate the same way: a point right of centre moves up (towards row 0)
    x = torch.zeros(1, 1, 41, 41)
    x[0, 0, 20, 35] = 1.0
    y = rotate(x, math.radians(20))
    rows = torch.arange(41, dtype=torch.float32)
    centre_row = (y[0, 0].sum(1) * rows).sum() / y.sum()
    assert centre_row < 20 - 3


def test_zero_outside_and_shape():
    x = torch.ones(1, 1, 16, 24)
    y = rotate(x, math.pi / 4)
    assert y.shape == x.shape
    assert y[0, 0, 0, 0] == 0 and y[0, 0, 8, 12] > 0.99


def test_lift_values_and_lemma():
    x = torch.randn(2, 3, 17, 17, dtype=torch.float64)
    n = 36
    lx = lift(x, n)
    assert lx.shape == (2, n, 3, 17, 17)
    torch.testing.assert_close(lx[:, 0], x)
    torch.testing.assert_close(lx[:, 9], torch.rot90(x, 1, dims=(-2, -1)))
    torch.testing.assert_close(lx[:, 5], rotate(x, 2 * math.pi * 5 / n))
    # paper Lemma: R_n(T_g f) = rho_reg(-g) R_n(f), g = 90 degrees = 9 of 36 channels
    lhs = lift(torch.rot90(x, 1, dims=(-2, -1)), n)
    torch.testing.assert_close(lhs, torch.roll(lx, -9, dims=1), rtol=1e-5, atol=1e-5)
    # negative control: the other direction fails
    assert (lhs - torch.roll(lx, 9, dims=1)).abs().max() > 1e-2


@pytest.mark.parametrize("shape, n", [((2, 3, 17, 17), 36), ((1, 2, 12, 7), 36), ((1, 2, 9, 9), 6), ((1, 1, 8, 5), 5)])
def test_lift_turns_exactly_by_grid_permutations(shape, n):
    """Every lifted map equals rotate() at its angle, and for even n the second half is the
    first flipped on both axes bit for bit (etn.nn.correlation's half_turns relies on it)."""
    x = torch.randn(*shape, dtype=torch.float64)
    lx = lift(x, n)
    for i in range(n):
        torch.testing.assert_close(lx[:, i], rotate(x, 2 * math.pi * i / n), rtol=1e-9, atol=1e-9)
    if n % 2 == 0:
        assert torch.equal(lx[:, n // 2 :], lx[:, : n // 2].flip(-2, -1))
    if shape[-1] == shape[-2] and n % 4 == 0:
        assert torch.equal(lx[:, n // 4 : n // 2], torch.rot90(lx[:, : n // 4], 1, dims=(-2, -1)))
