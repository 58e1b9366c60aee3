"""f_p: pick-position logits rotate with the observation."""

import torch

from etn.models import EquivariantPick, ModelConfig

TINY = ModelConfig(unet_widths=(2, 2, 3, 3, 4), angle_widths=(1, 1, 1))


def rot(x, k=1):
    return torch.rot90(x, k, dims=(-2, -1))


def test_c4_pick_equivariant_90():
    torch.manual_seed(0)
    model = EquivariantPick(TINY.replace(group_order=4)).double()
    obs = torch.randn(2, 4, 64, 64, dtype=torch.float64)
    y = model(obs)
    assert y.shape == (2, 64, 64)
    for k in (1, 2, 3):
        torch.testing.assert_close(model(rot(obs, k)), rot(y, k), rtol=1e-6, atol=1e-8)


def test_c6_pick_equivariant_180_non_square():
    torch.manual_seed(1)
    model = EquivariantPick(TINY.replace(group_order=6)).double()
    obs = torch.randn(1, 4, 64, 32, dtype=torch.float64)
    torch.testing.assert_close(model(rot(obs, 2)), rot(model(obs), 2), rtol=1e-6, atol=1e-8)
    # negative control: 90 degrees is not in C6
    sq = torch.randn(1, 4, 32, 32, dtype=torch.float64)
    assert (model(rot(sq)) - rot(model(sq))).abs().max() > 1e-3


def test_batched_equals_per_sample():
    torch.manual_seed(2)
    model = EquivariantPick(TINY)
    obs = torch.randn(3, 4, 32, 48)
    y = model(obs)
    for i in range(3):
        torch.testing.assert_close(model(obs[i : i + 1]), y[i : i + 1], rtol=1e-4, atol=1e-5)
