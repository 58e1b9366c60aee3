"""Equivariant place: the paper's Proposition 2 on the pixel grid, batching, initial loss."""

import math

import pytest
import torch
import torch.nn.functional as F

from etn.models import EquivariantPlace, ModelConfig, crop_around
from etn.nn.correlation import correlate_direct

# C4 intermediate group so that 90-degree rotations are exact; 36 place rotations,
# so 90 degrees = a shift of 9 channels.
CFG = ModelConfig(group_order=4, unet_widths=(2, 2, 3, 3, 4), crop_size=16, n_rotations=36)


def rot(x, k=1):
    return torch.rot90(x, k, dims=(-2, -1))


@pytest.fixture(scope="module", params=["input", "features"])
def setup(request):
    """Proposition 2 must hold wherever the scene is padded by the crop radius (place_border)."""
    torch.manual_seed(0)
    model = EquivariantPlace(CFG.replace(place_border=request.param)).double()
    obs = torch.randn(2, 4, 32, 48, dtype=torch.float64)  # non-square: rot90 changes the shape
    crop = torch.randn(2, 4, 17, 17, dtype=torch.float64)
    with torch.no_grad():
        base = model.place_logits_from_crop(obs, crop)
    return model, obs, crop, base


def test_shapes(setup):
    model, obs, crop, base = setup
    assert base.shape == (2, 36, 32, 48)
    assert model(obs, torch.tensor([[0, 0], [31, 47]])).shape == (2, 36, 32, 48)


@pytest.mark.parametrize("g1", [0, 1, 2, 3])
@pytest.mark.parametrize("g2", [0, 1, 2, 3])
def test_proposition_2(setup, g1, g2):
    """f(T_g1 c, T_g2 o) = rho_reg(g2 - g1) T_g2 f(c, o): pure pick (g2=0), pure place (g1=0),
    invariance (g1=g2) and the general case."""
    model, obs, crop, base = setup
    with torch.no_grad():
        lhs = model.place_logits_from_crop(rot(obs, g2), rot(crop, g1))
    rhs = torch.roll(rot(base, g2), 9 * (g2 - g1), dims=1)
    torch.testing.assert_close(lhs, rhs, rtol=1e-4, atol=1e-8)
    if (g2 - g1) % 2:
        # negative control: the wrong channel-shift direction must fail (a shift of 9 and of
        # -9 differ unless g2 - g1 is a half turn)
        wrong = torch.roll(rot(base, g2), -9 * (g2 - g1), dims=1)
        assert (lhs - wrong).abs().max() > 1e-3 * base.abs().max()


def test_place_border_features_runs_phi_on_the_scene_alone_and_pads_its_features():
    torch.manual_seed(0)
    model = EquivariantPlace(CFG.replace(place_border="features")).double()
    obs = torch.randn(1, 4, 32, 48, dtype=torch.float64)
    seen = []
    model.phi.register_forward_hook(lambda module, args, out: seen.append(args[0].shape[-2:]))
    with torch.no_grad():
        features = model.scene_features(obs)
    r = CFG.crop_size // 2
    assert seen == [(32, 48)] and features.shape[-2:] == (32 + 2 * r, 48 + 2 * r)
    frame = features.clone()
    frame[..., r:-r, r:-r] = 0
    assert features[..., r:-r, r:-r].abs().min() > 0 and frame.abs().max() == 0  # phi's map, then a frame of zeros
    # the logits are the correlation of exactly these padded features (computed on shorter FFTs)
    crop = model.crop(obs, torch.tensor([[5, 40]]))
    with torch.no_grad():
        logits = model.place_logits_from_crop(obs, crop)
        expect = correlate_direct(features, model.kernels(crop)) * model.scale
    torch.testing.assert_close(logits, expect, rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError, match="place_border must be one of input, features, got 'edge'"):
        ModelConfig(place_border="edge")


def test_non_equivariant_psi_breaks_proposition_2(setup):
    model, obs, crop, _ = setup
    broken = EquivariantPlace(CFG).double()
    broken.load_state_dict(model.state_dict())
    broken.psi.lift = torch.nn.Conv2d(4, broken.psi.lift.out_channels, 3, padding=1).double()
    with torch.no_grad():
        base = broken.place_logits_from_crop(obs, crop)
        lhs = broken.place_logits_from_crop(obs, rot(crop, 1))
    assert (lhs - torch.roll(base, -9, dims=1)).abs().max() > 1e-3 * base.abs().max()


def _rot_uv(uv, k, h, w):
    uv = uv.clone()
    for _ in range(k % 4):
        uv = torch.stack((w - 1 - uv[:, 1], uv[:, 0]), dim=1)
        h, w = w, h
    return uv


def test_forward_scene_rotation(setup):
    # rotating the whole scene (obs and pick pixel) rotates the crop with it: g1 = g2, so
    # the logits only rotate spatially (no channel shift)
    model, obs, _, _ = setup
    uv = torch.tensor([[5, 40], [16, 3]])
    with torch.no_grad():
        y = model(obs, uv)
        y1 = model(rot(obs), _rot_uv(uv, 1, 32, 48))
    torch.testing.assert_close(y1, rot(y), rtol=1e-4, atol=1e-8)


def test_batched_equals_per_sample(setup):
    model, obs, crop, base = setup
    with torch.no_grad():
        for b in range(2):
            single = model.place_logits_from_crop(obs[b : b + 1], crop[b : b + 1])
            torch.testing.assert_close(single, base[b : b + 1], rtol=1e-6, atol=1e-9)
        # each sample uses its own kernels: swapping crops changes the result
        swapped = model.place_logits_from_crop(obs, crop.flip(0))
    assert (swapped - base).abs().max() > 1e-3 * base.abs().max()


def test_crop_is_centred_on_pick_pixel():
    obs = torch.arange(2 * 1 * 32 * 48, dtype=torch.float32).reshape(2, 1, 32, 48)
    uv = torch.tensor([[0, 47], [10, 20]])
    c = crop_around(obs, uv, 8)
    assert c.shape == (2, 1, 17, 17)
    assert c[0, 0, 8, 8] == obs[0, 0, 0, 47] and c[1, 0, 8, 8] == obs[1, 0, 10, 20]
    assert c[1, 0, 0, 0] == obs[1, 0, 2, 12]
    assert (c[0, 0, :8] == 0).all() and (c[0, 0, :, 9:] == 0).all()
    with pytest.raises(ValueError):
        crop_around(obs, torch.tensor([[32, 0], [0, 0]]), 8)


def test_crop_keeps_the_observation_layout():
    """A channels-last scene gives a channels-last crop (psi then runs channels-last, as f_p and
    phi do on the CPU), with the same values as the standard-layout crop."""
    obs = torch.randn(2, 4, 32, 48)
    uv = torch.tensor([[0, 47], [10, 20]])
    plain, last = crop_around(obs, uv, 8), crop_around(obs.contiguous(memory_format=torch.channels_last), uv, 8)
    assert plain.is_contiguous()
    assert last.is_contiguous(memory_format=torch.channels_last) and not last.is_contiguous()
    assert torch.equal(plain, last)


def _steps_to_learn_one_sample(model, steps=30):
    """Adam steps (lr 1e-3) until the place argmax is one sample's label; None if never."""
    obs, pick = torch.randn(1, 4, 32, 32), torch.tensor([[10, 12]])
    target = torch.tensor([(3 * 32 + 20) * 32 + 7])  # rotation bin 3, pixel (20, 7)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    for step in range(1, steps + 1):
        loss = F.cross_entropy(model(obs, pick).flatten(1), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        with torch.no_grad():
            if int(model(obs, pick).flatten(1).argmax()) == int(target):
                return step
    return None


def test_logit_scale_lets_one_sample_be_learned_in_a_few_steps():
    """The 1/sqrt(k S^2) temperature learns a sample in < 30 steps; the old 1/(k S^2) does not."""
    # zero padding and the relu head, as when the temperature was chosen: this one toy sample is too
    # close to the 30-step cap otherwise (over seeds 0-5, with a 100-step cap, the mean steps are
    # 23 against 47 with zeros and the relu head, 24 against 36 with the sum head)
    config = ModelConfig(group_order=4, unet_widths=(2, 2, 2, 2, 2), crop_size=16, n_rotations=8, padding="zeros",
                         unet_head_input="relu")
    torch.manual_seed(0)
    model = EquivariantPlace(config)
    assert model.scale == pytest.approx(1 / math.sqrt(config.place_channels * 17 * 17))
    assert _steps_to_learn_one_sample(model) is not None
    torch.manual_seed(0)
    flat = EquivariantPlace(config)
    flat.scale = 1.0 / (config.place_channels * 17 * 17)
    assert _steps_to_learn_one_sample(flat) is None
