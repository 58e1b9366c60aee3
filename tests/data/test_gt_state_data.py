"""The ground-truth state through demos -> episodes -> dataset, and its SE(2) augmentation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etn import geometry
from etn import state as gt
from etn.data.augment import SE2Transform, transform_state
from etn.data.dataset import DemoDataset
from etn.data.episodes import FORMAT_VERSION, EpisodeDir, episode_filename, load_episode, save_episode


def _compose(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def _inverse(a):
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]])


def _pose(row):
    return np.array([row[gt.X], row[gt.Y], math.atan2(row[gt.SIN], row[gt.COS])])


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.fixture(scope="module")
def bi_demo(tmp_path_factory):
    from etn.demos import generate

    out = tmp_path_factory.mktemp("gt") / "block-insertion-train"
    generate("block-insertion", "train", 1, out, progress=False)
    return out


def test_demos_store_the_state_of_every_observation(bi_demo):
    ep = EpisodeDir(bi_demo)[0]
    assert ep.format_version == FORMAT_VERSION == 3 and ep.has_state
    assert ep.state.shape == (ep.n_obs, 2, gt.N_FEATURES) and ep.state.dtype == np.float32
    np.testing.assert_array_equal(ep.obs(0)["state"], ep.state[0])
    # the demonstrated pick lies on the block (slot 0): within its bounding box of the block frame
    block = _pose(ep.state[0, 0])
    local = _compose(_inverse(block), [*ep.pick[0][:2], 0.0])
    assert np.all(np.abs(local[:2]) <= ep.state[0, 0, gt.SX:gt.SY + 1])


def test_older_episodes_without_a_state_still_load(bi_demo, tmp_path):
    ep = load_episode(next(bi_demo.glob("*.npz")))
    ep.state, ep.format_version = None, 2
    folder = tmp_path / "old"
    folder.mkdir()
    save_episode(folder / episode_filename(0, ep.seed), ep)
    again = EpisodeDir(folder)[0]
    assert not again.has_state and again.format_version == 2 and "state" not in again.obs(0)
    data = DemoDataset(folder, 1)
    assert not data.has_state and data.episodes_without_state == 1
    assert "state" not in data.sample(0, np.random.default_rng(0))


def test_augmentation_moves_state_and_actions_together(bi_demo):
    """Under a random SE(2) motion of the table the pick stays at the same place on the block
    and the place keeps its pose relative to the fixture (both rigid in the world)."""
    plain = DemoDataset(bi_demo, 1, augment=False).sample(0, np.random.default_rng(0))
    data = DemoDataset(bi_demo, 1, augment=True)

    def relative(s):
        block, fixture = _pose(s["state"][0].numpy()), _pose(s["state"][1].numpy())
        pick = np.array([*s["pick_xy"].numpy(), float(s["pick_theta"])])
        place = np.array([*s["place_xy"].numpy(), float(s["place_theta"])])
        return _compose(_inverse(block), pick), _compose(_inverse(fixture), place)

    pick0, place0 = relative(plain)
    rng = np.random.default_rng(3)
    turned = 0
    for _ in range(5):
        s = data.sample(0, rng)
        pick, place = relative(s)
        np.testing.assert_allclose(pick[:2], pick0[:2], atol=1e-4)
        np.testing.assert_allclose(place[:2], place0[:2], atol=1e-4)
        assert abs(_wrap(pick[2] - pick0[2])) < 1e-4 and abs(_wrap(place[2] - place0[2])) < 1e-4
        np.testing.assert_array_equal(s["state"][:, gt.SX:], plain["state"][:, gt.SX:])  # sizes, presence
        # the pixels follow the world points: the pick cell holds the augmented pick point
        assert tuple(s["pick_uv"].tolist()) == pytest.approx(geometry.world_to_pixel(s["pick_xy"].numpy()), abs=1)
        turned += abs(_wrap(float(s["pick_theta"]) - float(plain["pick_theta"]))) > 0.1
    assert turned >= 3


def test_a_batch_without_images_draws_the_same_poses_and_states(bi_demo):
    """``images=False`` (the GT-state agents' batches) skips the warp, nothing else: the same
    generator gives the same transforms, poses and states as a batch with images."""
    data = DemoDataset(bi_demo, 1, augment=True)
    full = data.batch(4, np.random.default_rng(7))
    bare = data.batch(4, np.random.default_rng(7), images=False)
    assert "color" in full and "depth" in full and "color" not in bare and "depth" not in bare
    assert set(full) - set(bare) == {"color", "depth"}
    for key in bare:
        np.testing.assert_array_equal(bare[key].numpy(), full[key].numpy(), err_msg=key)


def test_transform_state_turns_present_rows_only():
    state = np.stack([gt.state_row(0.5, 0.1, 0.2, (0.05, 0.06, 0.07)), gt.empty_state(1)[0]])
    t = SE2Transform(phi=math.pi / 2, pivot=(160.0, 80.0), shift=(0.0, 0.0))  # about the workspace centre
    out = transform_state(state, t, geometry.BOUNDS, geometry.PIXEL_SIZE)
    assert not out[1].any()
    # an image quarter turn CCW as displayed is a world turn of -90 degrees about the centre (0.5, 0)
    np.testing.assert_allclose(out[0, :2], [0.6, 0.0], atol=1e-6)
    np.testing.assert_allclose(math.atan2(out[0, gt.SIN], out[0, gt.COS]), 0.2 - math.pi / 2, atol=1e-6)
    np.testing.assert_array_equal(out[0, gt.SX:], state[0, gt.SX:])
