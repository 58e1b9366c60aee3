"""The baselines' building blocks: spatial soft-argmax, the mixture head, pose vectors, Form2Fit's descriptors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from etn.agents.actions import ACTION_DIM, ActionCoder
from etn.models.form2fit import AffordanceFCN, DescriptorFCN
from etn.models.regression import ConvMLP, MixtureMLP
from etn.nn import mdn
from etn.nn.spatial_softmax import SpatialSoftArgmax


@pytest.fixture(autouse=True, scope="module")
def _one_thread(one_thread):
    yield


def test_spatial_soft_argmax_finds_a_peak():
    x = torch.zeros(1, 2, 9, 5)
    x[0, 0, 0, 4] = 50.0  # first row, last column
    x[0, 1, 4, 2] = 50.0  # the centre
    points = SpatialSoftArgmax()(x)
    torch.testing.assert_close(points, torch.tensor([[[-1.0, 1.0], [0.0, 0.0]]]), atol=1e-4, rtol=0)


def test_mixture_likelihood_and_mode():
    logits = torch.tensor([[0.0, 3.0]])
    means = torch.tensor([[[0.0, 0.0], [1.0, -1.0]]])
    log_std = torch.full((1, 2, 2), -2.0)
    params = (logits, means, log_std)
    torch.testing.assert_close(mdn.mode(params), torch.tensor([[1.0, -1.0]]))
    assert mdn.nll(params, torch.tensor([[1.0, -1.0]])) < mdn.nll(params, torch.tensor([[0.5, -0.5]]))
    # a single unit Gaussian: -log N(0; 0, 1) = D/2 log(2 pi)
    one = (torch.zeros(1, 1), torch.zeros(1, 1, 3), torch.zeros(1, 1, 3))
    assert float(mdn.nll(one, torch.zeros(1, 3))) == pytest.approx(1.5 * math.log(2 * math.pi))


def test_the_regression_nets_take_their_inputs():
    torch.manual_seed(0)
    logits, means, log_std = ConvMLP("lite", dim=ACTION_DIM)(torch.randn(2, 4, 64, 32))
    assert logits.shape == (2, 8) and means.shape == log_std.shape == (2, 8, ACTION_DIM)
    with pytest.raises(ValueError, match=r"expected \(B, 16\) features"):
        MixtureMLP(16, 4)(torch.zeros(1, 15))


def test_pose_vectors_round_trip():
    coder = ActionCoder()
    batch = {"pick_xy": torch.tensor([[0.3, -0.4]]), "pick_theta": torch.tensor([0.5]),
             "place_xy": torch.tensor([[0.7, 0.45]]), "place_theta": torch.tensor([-3.0])}
    v = coder.pose_targets(batch)
    assert v.shape == (1, ACTION_DIM)
    np.testing.assert_allclose(v[0, :2].numpy(), [(0.3 - 0.5) / 0.25, -0.4 / 0.25], atol=1e-6)
    # the place carries the turn (place yaw - pick yaw), which augmentation leaves unchanged
    np.testing.assert_allclose(v[0, 6:].numpy(), [math.cos(-3.5), math.sin(-3.5)], atol=1e-6)
    turned = dict(batch, pick_theta=batch["pick_theta"] + 1.2, place_theta=batch["place_theta"] + 1.2)
    np.testing.assert_allclose(coder.pose_targets(turned)[0, 4:].numpy(), v[0, 4:].numpy(), atol=1e-6)
    action = coder.action_from_vector(v[0].numpy())
    np.testing.assert_allclose(action["pick"], (0.3, -0.4, 0.5), atol=1e-6)
    np.testing.assert_allclose(action["place"], (0.7, 0.45, -3.0), atol=1e-6)
    far = coder.action_from_vector(np.array([9.0, -9.0, 1.0, 0.0] * 2))  # clipped into the workspace
    assert 0.25 <= far["pick"][0] < 0.75 and -0.5 <= far["pick"][1] < 0.5


def test_form2fit_descriptors_match_an_unturned_pick_on_itself():
    torch.manual_seed(0)
    obs = torch.randn(1, 4, 64, 48)
    uv = torch.tensor([[30, 20]])
    desc = DescriptorFCN("lite", dim=8, n_rotations=8, crop_size=16)
    with torch.no_grad():
        d_pick, d_place = desc.pick_descriptors(obs, uv), desc.place_descriptors(obs, uv)
        logits = desc.match_logits(obs, uv, uv)
    assert d_pick.shape == (1, 8, 8) and d_place.shape == (1, 8)
    torch.testing.assert_close(d_pick.norm(dim=-1), torch.ones(1, 8))
    torch.testing.assert_close(d_pick[:, 0], d_place, atol=1e-5, rtol=0)  # rotation bin 0: the crop itself
    assert int(logits.argmax()) == 0 and float(logits[0, 0]) == pytest.approx(0.0, abs=1e-3)
    assert AffordanceFCN("lite")(obs).shape == (1, 64, 48)


@pytest.mark.parametrize("turn_degrees", [90.0, 60.0, -130.0, 10.0])
def test_form2fit_turned_pick_crop_matches_the_place_at_the_demonstrated_rotation(turn_degrees):
    """The rotation convention end to end: a scene holding a pattern at A and the same pattern
    turned by a world yaw at B; with the whole crop as a descriptor, the best match is the
    rotation bin the action coder gives the demonstration (pick at A, place at B)."""
    from etn import geometry

    coder = ActionCoder(n_rotations=36)
    turn = math.radians(turn_degrees)
    a, b = np.array([0.40, -0.20]), np.array([0.60, 0.15])
    rows, cols = geometry.HEIGHTMAP_SHAPE
    v, u = np.meshgrid(np.arange(cols), np.arange(rows))
    x = geometry.BOUNDS[0, 0] + (v + 0.5) * geometry.PIXEL_SIZE
    y = geometry.BOUNDS[1, 0] + (u + 0.5) * geometry.PIXEL_SIZE

    def pattern(dx, dy):  # an L of two bars, 3 and 2 cm long, 1.2 cm wide: no symmetry
        return (((-0.006 <= dx) & (dx < 0.03) & (np.abs(dy) < 0.006))
                | ((-0.006 <= dy) & (dy < 0.02) & (np.abs(dx) < 0.006)))

    c, s = math.cos(turn), math.sin(turn)
    img = pattern(x - a[0], y - a[1]) | pattern(c * (x - b[0]) + s * (y - b[1]), -s * (x - b[0]) + c * (y - b[1]))
    obs = torch.zeros(1, 4, rows, cols)
    obs[0, 3] = torch.from_numpy(img.astype(np.float32))
    desc = DescriptorFCN("lite", dim=4, n_rotations=36, crop_size=32)
    desc.centre = lambda crops: torch.nn.functional.normalize(crops.flatten(1), dim=1)  # the crop itself
    desc.dim = 4 * 33 * 33
    pick_uv, place_uv = torch.tensor([coder.pixel(a)]), torch.tensor([coder.pixel(b)])
    with torch.no_grad():
        logits = desc.match_logits(obs, pick_uv, place_uv)[0]
    label = coder.place_bin(0.0, turn)
    assert min((int(logits.argmax()) - label) % 36, (label - int(logits.argmax())) % 36) <= 1, \
        (int(logits.argmax()), label)
