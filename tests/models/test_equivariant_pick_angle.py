"""f_theta: rotating the scene and the pick pixel shifts the 18 angle bins."""

import math

import torch
import torch.nn.functional as F

from etn.models import EquivariantPickAngle, ModelConfig
from etn.nn.rotate import rotate

CFG = ModelConfig(angle_widths=(2, 2, 2), angle_crop_size=32)


def rot_uv(uv, k, h, w):
    """Pixel (u, v) of an (h, w) map -> its position after torch.rot90(., k) (CCW)."""
    uv = uv.clone()
    for _ in range(k % 4):
        uv = torch.stack((w - 1 - uv[:, 1], uv[:, 0]), dim=1)
        h, w = w, h
    return uv


def test_rot_uv_helper():
    x = torch.randn(1, 1, 6, 4)
    uv = torch.tensor([[1, 3]])
    for k in range(4):
        r = rot_uv(uv, k, 6, 4)
        assert torch.rot90(x, k, dims=(-2, -1))[0, 0, r[0, 0], r[0, 1]] == x[0, 0, 1, 3]


def test_quarter_turns_shift_nine_bins_and_half_turn_invariance():
    torch.manual_seed(0)
    model = EquivariantPickAngle(CFG).double()
    h, w = 40, 24
    obs = torch.randn(2, 4, h, w, dtype=torch.float64)
    uv = torch.tensor([[3, 20], [20, 10]])  # one near the border: the crop is zero-padded
    y = model(obs, uv)
    assert y.shape == (2, 18)
    for k in (1, 2, 3):
        yk = model(torch.rot90(obs, k, dims=(-2, -1)), rot_uv(uv, k, h, w))
        # 90 degrees = 9 generator steps of C36 = a shift of 9 of the 18 bins (mod 18)
        torch.testing.assert_close(yk, torch.roll(y, 9 * k, dims=1), rtol=1e-6, atol=1e-9)
    # negative control: the unrotated pick pixel gives a different crop
    y_wrong = model(torch.rot90(obs, 1, dims=(-2, -1)), uv)
    assert (y_wrong - torch.roll(y, 9, dims=1)).abs().max() > 1e-4
    # negative control: the logits are not trivially constant, so a zero shift fails
    assert (model(torch.rot90(obs, 1, dims=(-2, -1)), rot_uv(uv, 1, h, w)) - y).abs().max() > 1e-4


def test_bin_direction_counter_clockwise():
    # 90 degrees is half the bins' period (a shift of 9 equals a shift of -9), so the
    # direction needs a non-grid angle, which deep nets with pooling only approximate.
    # Check it on the model's first layer, where the quotient fields are defined: a smooth
    # bar rotated by +30 degrees (CCW as displayed) must roll the 18 fibre values by +3.
    for seed in range(3):
        torch.manual_seed(seed)
        lift = EquivariantPickAngle(CFG).lift.double()
        s = 33
        rows, cols = torch.meshgrid(torch.arange(s) - 16.0, torch.arange(s) - 16.0, indexing="ij")
        x, y = cols, -rows  # displayed coordinates, y up
        a = math.radians(20)  # no mirror symmetry about the bin grid
        along, across = x * math.cos(a) + y * math.sin(a), -x * math.sin(a) + y * math.cos(a)
        bar = torch.exp(-((along / 6.0) ** 2 + (across / 2.0) ** 2) / 2)
        crop = torch.stack([bar * c for c in (1.0, -0.5, 0.7, 2.0)])[None].double()
        # first quotient field at the centre pixel (channels component-major: (18, fields))
        f0 = lift(crop)[0, :, 16, 16].view(18, -1)[:, 0]
        f30 = lift(rotate(crop, math.radians(30)))[0, :, 16, 16].view(18, -1)[:, 0]
        good = (f30 - torch.roll(f0, 3)).abs().max()
        bad = (f30 - torch.roll(f0, -3)).abs().max()
        assert good < 0.25 * bad, (good, bad)


def test_batched_equals_per_sample_and_angles():
    torch.manual_seed(1)
    model = EquivariantPickAngle(CFG)
    obs = torch.randn(3, 4, 32, 32)
    uv = torch.tensor([[0, 0], [31, 5], [16, 16]])
    y = model(obs, uv)
    for i in range(3):
        torch.testing.assert_close(model(obs[i : i + 1], uv[i : i + 1]), y[i : i + 1], rtol=1e-4, atol=1e-5)
    assert torch.allclose(model.bin_angles()[9], torch.tensor(math.pi / 2, dtype=torch.float64))
    loss = F.cross_entropy(y, torch.tensor([0, 4, 17]))
    assert abs(loss.item() - math.log(18)) < 1.0
