"""SE(2) augmentation keeps image and actions consistent; the action coder round-trips."""

import math

import numpy as np
import pytest
import torch

from etn import geometry
from etn.agents.actions import ActionCoder
from etn.data.augment import SE2Transform, background_fill, random_transform


def test_quarter_turn_about_centre_is_rot90():
    x = torch.randn(3, 8, 8)
    t = SE2Transform(phi=math.pi / 2, pivot=(4.0, 4.0), shift=(0.0, 0.0))
    assert torch.equal(t.warp(x), torch.rot90(x, 1, dims=(-2, -1)))


@pytest.mark.parametrize("seed", range(5))
def test_warp_moves_a_marked_cell_where_apply_to_pixel_says(seed):
    rng = np.random.default_rng(seed)
    img = torch.zeros(1, 40, 30)
    p = (int(rng.integers(10, 30)), int(rng.integers(8, 22)))
    # a 3x3 blob: nearest-neighbour rotation may drop single cells, never a blob's centre
    img[0, p[0] - 1 : p[0] + 2, p[1] - 1 : p[1] + 2] = 1.0
    t = random_transform((40, 30), [p], rng, max_shift=5)
    r, c = t.apply_to_pixel(p)
    assert t.warp(img)[0, round(r), round(c)] == 1.0


def test_a_turned_scene_shows_the_empty_table_where_the_view_ends():
    """Out-of-view cells take the background (the table's median colour, height 0), not black."""
    color = torch.full((40, 20, 3), 51, dtype=torch.uint8)
    color[18:22, 8:12] = torch.tensor([200, 30, 30], dtype=torch.uint8)  # a red block in the middle
    depth = torch.zeros(40, 20)
    depth[18:22, 8:12] = 0.04
    fill = background_fill(color)
    assert fill == [51.0, 51.0, 51.0, 0.0]
    t = SE2Transform(phi=math.pi / 4, pivot=(20.0, 10.0), shift=(0.0, 0.0))
    planes = torch.cat((color.permute(2, 0, 1).float(), depth[None]))
    out = t.warp(planes, fill=fill)
    assert torch.equal(out[:, 0, 0], torch.tensor([51.0, 51.0, 51.0, 0.0]))  # a corner: outside before the turn
    assert torch.equal(out[:, 20, 10], planes[:, 20, 10])  # the block, at the pivot, is still there
    assert torch.equal(t.warp(planes)[:3, 0, 0], torch.zeros(3))  # without a fill: black
    with pytest.raises(ValueError, match="fill has 3 values for 4 channels"):
        t.warp(planes, fill=fill[:3])


def test_random_transform_keeps_pixels_inside():
    rng = np.random.default_rng(0)
    pts = [(5, 5), (300, 150)]
    for _ in range(20):
        t = random_transform((320, 160), pts, rng)
        for p in pts:
            r, c = t.apply_to_pixel(p)
            assert 0 <= r < 320 and 0 <= c < 160


def test_world_yaw_follows_image_rotation():
    # An object axis along world +x (yaw 0) appears along +col. After a CCW (as displayed)
    # image rotation by 90 deg, +col points to -row, i.e. world -y: yaw -90 deg.
    t = SE2Transform(phi=math.pi / 2, pivot=(0.0, 0.0), shift=(0.0, 0.0))
    r0, c0 = t.apply_to_pixel((-0.5, -0.5))
    r1, c1 = t.apply_to_pixel((-0.5, 0.5))  # one column to the right (+x)
    dy, dx = r1 - r0, c1 - c0  # rows are +y, cols +x
    assert math.isclose(math.atan2(dy, dx), t.world_yaw, abs_tol=1e-9)


@pytest.mark.parametrize("pick_theta", [0.0, 0.3, -1.2, 2.9])
@pytest.mark.parametrize("turn", [0.0, math.pi / 2, -2.0, 3.0])
def test_coder_round_trip(pick_theta, turn):
    coder = ActionCoder()
    place_theta = geometry.wrap_angle(pick_theta + turn)
    pb = coder.pick_bin(pick_theta)
    decoded_pick = coder.pick_theta(pb)
    # bilateral gripper: equal modulo pi within half a bin
    d = (decoded_pick - pick_theta + math.pi / 2) % math.pi - math.pi / 2
    assert abs(d) <= math.pi / 36 + 1e-9
    k = coder.place_bin(decoded_pick, geometry.wrap_angle(decoded_pick + turn))
    decoded_place = coder.place_theta(decoded_pick, k)
    e = geometry.wrap_angle(decoded_place - decoded_pick - turn)
    assert abs(e) <= math.pi / 36 + 1e-9


def test_pixel_round_trip_is_cell_centre():
    coder = ActionCoder()
    for xy in [(0.25, -0.5), (0.5, 0.0), (0.7499, 0.4999)]:
        uv = coder.pixel(xy)
        x, y = coder.world_xy(uv)
        assert abs(x - xy[0]) <= geometry.PIXEL_SIZE and abs(y - xy[1]) <= geometry.PIXEL_SIZE
