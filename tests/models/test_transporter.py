"""Transporter Net baseline: output conventions, Proposition 1, and what it lacks (scene equivariance).

Small random nets and images keep this fast; every symmetry is checked on the pixel
grid with quarter turns (exact permutations), to float rounding.
"""

import math

import pytest
import torch
import torch.nn as nn
import torch.nn.functional as F

from etn.models.config import ModelConfig
from etn.models.place import EquivariantPlace
from etn.models.transporter import TransporterPick, TransporterPickRotated, TransporterPlace, square_side
from etn.nn.rotate import rotate

H, W = 48, 32  # multiples of 16 so that the equivariant positive control accepts them
TINY = (4, 8, 8)


@pytest.fixture(autouse=True, scope="module")
def _one_thread(one_thread):
    yield


def rot90(x, k=1):
    return torch.rot90(x, k, dims=(-2, -1))


def rel_err(a, b):
    return ((a - b).abs().max() / b.abs().max()).item()


def generic(model):
    """Random weights everywhere (the init zeroes residual branches): symmetries are checked
    for a generic net, not for the nearly-linear one at initialisation."""
    for m in model.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight)
            nn.init.normal_(m.bias, std=0.1)
    return model.eval()


@pytest.fixture(scope="module")
def place():
    torch.manual_seed(0)
    return generic(TransporterPlace(widths=TINY, crop_size=16))


# -- shapes and batching ---------------------------------------------------------


def test_shapes_and_batched_equals_per_sample(place):
    torch.manual_seed(1)
    obs = torch.randn(3, 4, H, W)
    uv = torch.tensor([[10, 20], [0, 31], [47, 0]])  # includes corners: crops reach outside
    with torch.no_grad():
        out = place(obs, uv)
        assert out.shape == (3, 36, H, W)
        for i in range(3):
            torch.testing.assert_close(out[i : i + 1], place(obs[i : i + 1], uv[i : i + 1]), rtol=1e-4, atol=1e-5)
        pick = TransporterPick(TINY)
        p = pick(obs)
        assert p.shape == (3, H, W)
        torch.testing.assert_close(p[1:2], pick(obs[1:2]), rtol=1e-4, atol=1e-6)
        rotated = TransporterPickRotated(TINY, n_angles=18, chunk_size=10)
        r = rotated(obs[:2])
        assert r.shape == (2, 18, H, W)
        torch.testing.assert_close(r[1:2], rotated(obs[1:2]), rtol=1e-4, atol=1e-6)


def test_initial_place_loss_is_not_saturated():
    torch.manual_seed(0)
    model = TransporterPlace(widths=(8, 16, 16), crop_size=16)
    obs = torch.randn(2, 4, H, W)
    logits = model(obs, torch.tensor([[20, 10], [30, 20]])).flatten(1)
    loss = F.cross_entropy(logits, torch.tensor([5, 40_000]))
    assert abs(loss.item() - math.log(36 * H * W)) < 0.3


# -- Proposition 1: rotating the picked object permutes the angle channels by -g --


@pytest.mark.parametrize("k", [1, 2, 3])
def test_proposition_1_crop_rotation_shifts_channels(place, k):
    torch.manual_seed(2)
    obs = torch.randn(2, 4, H, W)
    context = place.crop(obs, torch.tensor([[20, 12], [5, 30]]))
    with torch.no_grad():
        base = place.place_logits_from_crop(obs, context)
        turned = place.place_logits_from_crop(obs, rot90(context, k))
    # The object already turned by g = k*90 deg needs g less: channel m of the new map is
    # channel m + 9k of the old one (36 channels, 10 deg each), i.e. rho_reg(-g).
    torch.testing.assert_close(turned, torch.roll(base, -9 * k, dims=1), rtol=1e-4, atol=1e-5)


def test_channel_k_is_the_object_turned_by_plus_k_steps():
    # With identity phi and psi the place score is template matching, so the convention
    # can be read off: a copy of the picked pattern turned by +90 deg (rot90, CCW as
    # displayed) elsewhere in the scene is found in channel 9, and one turned by +30 deg in 3.
    model = TransporterPlace(widths=(4,), crop_size=16, feature_dim=4)
    model.key, model.query = nn.Identity(), nn.Identity()
    pattern = torch.zeros(4, 9, 9)
    pattern[:, 1:8, 3] = 1.0  # an L: vertical bar ...
    pattern[:, 7, 3:7] = 1.0  # ... and a foot to the right
    obs = torch.zeros(1, 4, 96, 96)
    obs[0, :, 10:19, 10:19] = pattern  # picked object, centre (14, 14)
    obs[0, :, 60:69, 10:19] = rot90(pattern)  # centre (64, 14)
    obs[0, :, 40:49, 60:69] = rotate(pattern[None], math.radians(30))[0]  # centre (44, 64)
    with torch.no_grad():
        logits = model(obs, torch.tensor([[14, 14]]))[0]
    assert logits[:, 64, 14].argmax().item() == 9
    assert logits[:, 44, 64].argmax().item() == 3
    assert logits[:, 14, 14].argmax().item() == 0


# -- the symmetry the baseline does not have (negative control) -------------------


def scene_rotation_errors(model, obs, uv):
    """Relative errors of the two scene-rotation identities of the paper's Proposition 2:
    (a) rotate scene and pick pixel together: f(T o, T uv) = T f(o, uv);
    (b) rotate the scene but not the crop: f(T o, c) = roll(T f(o, c), +9)."""
    uv2 = torch.tensor([[obs.shape[-1] - 1 - u_v[1], u_v[0]] for u_v in uv.tolist()])
    with torch.no_grad():
        base = model(obs, uv)
        whole = model(rot90(obs), uv2)
        crop = model.crop(obs, uv)
        scene_only = model.place_logits_from_crop(rot90(obs), crop)
    return rel_err(whole, rot90(base)), rel_err(scene_only, torch.roll(rot90(base), 9, dims=1))


def test_scene_rotation_check_passes_for_equivariant_place_but_fails_for_transporter(place):
    torch.manual_seed(3)
    obs = torch.randn(2, 4, H, W)
    uv = torch.tensor([[20, 12], [40, 3]])
    equivariant = EquivariantPlace(ModelConfig(group_order=4, unet_widths=(1, 1, 1, 1, 1), crop_size=16)).eval()
    a, b = scene_rotation_errors(equivariant, obs, uv)
    assert a < 1e-4 and b < 1e-4, (a, b)
    a, b = scene_rotation_errors(place, obs, uv)
    # The baseline's phi is a plain CNN: its place map does not follow the scene.
    assert a > 0.05 and b > 0.05, (a, b)


# -- parallel-jaw pick: the lifted input --------------------------------------------


def test_square_canvas_holds_any_rotation():
    assert square_side(320, 160) == 358  # >= the 357.8 diagonal, even margins
    assert square_side(24, 16) == 30
    for h, w in [(320, 160), (24, 16), (31, 17)]:
        s = square_side(h, w)
        assert s >= math.hypot(h, w) and (s - h) % 2 == 0 and (s - w) % 2 == 0


def test_pick_rotated_quarter_turn_shifts_angles_by_half():
    torch.manual_seed(4)
    obs = torch.randn(1, 4, 24, 16)
    plain = generic(TransporterPickRotated(TINY, n_angles=18))
    with torch.no_grad():
        base, turned = plain(obs), plain(rot90(obs))
    # Grasp j*10 deg in the scene is grasp j*10 + 90 deg in the turned scene: channel j -> j + 9
    # for j < 9, by construction (the same net sees the same rotated copy).
    torch.testing.assert_close(turned[:, 9:], rot90(base[:, :9]), rtol=1e-4, atol=1e-5)
    # The wrapped half would need theta and theta + pi to score alike, which a plain CNN does
    # not know (the gripper's bilateral symmetry is not built in).
    assert rel_err(turned[:, :9], rot90(base[:, 9:])) > 0.01
    # ... unless the two copies are averaged: then it is a cyclic shift by 9 (mod 18).
    torch.manual_seed(4)
    sym = generic(TransporterPickRotated(TINY, n_angles=18, bilateral=True))
    with torch.no_grad():
        base, turned = sym(obs), sym(rot90(obs))
    torch.testing.assert_close(turned, rot90(torch.roll(base, 9, dims=1)), rtol=1e-4, atol=1e-5)


class _HorizontalBar(nn.Module):
    """Fixed 'net' that scores horizontal bars in channel 0: (N, C, S, S) -> (N, 1, S, S)."""

    def forward(self, x):
        return F.conv2d(x[:, :1], torch.ones(1, 1, 1, 9) / 9, padding=(0, 4))


def test_pick_channel_j_is_a_grasp_at_plus_j_steps():
    model = TransporterPickRotated(TINY, n_angles=18)
    model.net = _HorizontalBar()
    bar = torch.zeros(1, 4, 33, 33)
    bar[:, :, 16, 10:23] = 1.0
    with torch.no_grad():
        for j in (0, 3, 9, 14):
            scene = rotate(bar, j * math.pi / 18)
            assert model(scene)[0, :, 16, 16].argmax().item() == j


def test_chunking_and_checkpointing_do_not_change_values_or_gradients():
    torch.manual_seed(5)
    obs = torch.randn(2, 4, 24, 16)
    target = torch.tensor([7, 3000])
    grads = []
    for chunk, ckpt in [(None, False), (8, False), (8, True)]:  # 8 images = 4 angles x B=2
        torch.manual_seed(6)
        model = generic(TransporterPickRotated(TINY, n_angles=18, chunk_size=chunk, checkpoint=ckpt)).train()
        loss = F.cross_entropy(model(obs).flatten(1), target)
        loss.backward()
        grads.append(torch.cat([p.grad.flatten() for p in model.parameters()]))
    # atol for the head bias, whose gradient is a cancelling sum (softmax is shift-invariant).
    scale = grads[0].abs().max().item()
    for g in grads[1:]:
        torch.testing.assert_close(g, grads[0], rtol=1e-4, atol=1e-5 * scale)
