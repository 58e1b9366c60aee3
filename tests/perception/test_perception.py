"""Heightmaps from RGB-D cameras: exact on synthetic views, close to the orthographic heightmap in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etn import geometry
from etn.perception import heightmap_from_cameras, points_from_depth

ROWS, COLS, FOCAL = 240, 320, 300.0
K = np.array([[FOCAL, 0, COLS / 2], [0, FOCAL, ROWS / 2], [0, 0, 1.0]])
#: a box (x, y ranges, height) on the table
BOX = ((0.45, 0.55), (-0.1, 0.05), 0.04)


def _down_camera(x, y, z=1.0, yaw=0.0):
    """Camera at (x, y, z) looking straight down; camera x along world (cos yaw, sin yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.eye(4)
    t[:3, :3] = np.array([[c, s, 0], [s, -c, 0], [0, 0, -1.0]])  # columns: camera x, y, z axes in the world
    t[:3, 3] = (x, y, z)
    return t


def _render(t):
    """Analytic depth and colour of the table with BOX, seen by camera T (pinhole K)."""
    r, c = np.mgrid[0:ROWS, 0:COLS]
    rays = np.stack([(c - K[0, 2]) / FOCAL, (r - K[1, 2]) / FOCAL, np.ones((ROWS, COLS))], -1) @ t[:3, :3].T
    depth = t[2, 3] / -rays[..., 2]  # to the table plane
    xy = t[:2, 3] + depth[..., None] * rays[..., :2]
    top = (t[2, 3] - BOX[2]) / -rays[..., 2]  # to the box's top plane
    xy_top = t[:2, 3] + top[..., None] * rays[..., :2]
    on_box = ((BOX[0][0] <= xy_top[..., 0]) & (xy_top[..., 0] <= BOX[0][1])
              & (BOX[1][0] <= xy_top[..., 1]) & (xy_top[..., 1] <= BOX[1][1]))
    depth = np.where(on_box, top, depth).astype(np.float32)
    color = np.zeros((ROWS, COLS, 3), np.uint8)
    color[on_box] = (255, 0, 0)
    color[~on_box] = (50, 50, 50)
    del xy
    return color, depth


def _box_cells(bounds=geometry.BOUNDS, ps=geometry.PIXEL_SIZE):
    h, w = geometry.heightmap_shape(bounds, ps)
    u, v = np.mgrid[0:h, 0:w]
    x, y = bounds[0, 0] + (v + 0.5) * ps, bounds[1, 0] + (u + 0.5) * ps
    return (BOX[0][0] < x) & (x < BOX[0][1]) & (BOX[1][0] < y) & (y < BOX[1][1])


def test_points_from_depth_inverts_the_pinhole_model_and_skips_invalid_pixels():
    depth = np.full((4, 5), 2.0, np.float32)
    depth[0, 0], depth[1, 1], depth[2, 2] = 0.0, np.nan, np.inf
    points, index = points_from_depth(depth, np.array([[2.0, 0, 2], [0, 4.0, 1], [0, 0, 1]]))
    assert len(points) == 17 and 0 not in index and 6 not in index and 12 not in index
    row, col = divmod(int(index[-1]), 5)
    np.testing.assert_allclose(points[-1], [(col - 2) * 2.0 / 2.0, (row - 1) * 2.0 / 4.0, 2.0])


def test_a_box_seen_from_above_has_its_height_and_colour_in_the_env_convention():
    t = _down_camera(0.5, 0.0, z=0.6)
    color, depth = _render(t)
    out = heightmap_from_cameras([color], [depth], [K], [t])
    h, w = geometry.HEIGHTMAP_SHAPE
    assert out["depth"].shape == (h, w) and out["depth"].dtype == np.float32 and out["color"].dtype == np.uint8
    box, seen = _box_cells(), out["seen"]
    inner = box & np.roll(box, 2, 0) & np.roll(box, -2, 0) & np.roll(box, 2, 1) & np.roll(box, -2, 1)
    assert seen[inner].all()
    np.testing.assert_allclose(out["depth"][inner], BOX[2], atol=1e-4)
    assert (out["color"][inner] == (255, 0, 0)).all()
    outside = seen & ~box & ~np.roll(box, 2, 0) & ~np.roll(box, -2, 0) & ~np.roll(box, 2, 1) & ~np.roll(box, -2, 1)
    assert outside.sum() > 1000 and np.abs(out["depth"][outside]).max() < 1e-4
    # rows run along +y: the box (y in [-0.1, 0.05]) sits in rows 128..176 of 320
    rows = np.flatnonzero(inner.any(axis=1))
    assert 127 <= rows.min() and rows.max() <= 176


def test_views_fuse_by_the_highest_point_and_unseen_cells_are_reported_or_filled():
    a, b = _down_camera(0.5, -0.25, z=0.8), _down_camera(0.5, 0.25, z=0.8, yaw=math.pi / 2)
    (ca, da), (cb, db) = _render(a), _render(b)
    one = heightmap_from_cameras([ca], [da], [K], [a])
    both = heightmap_from_cameras([ca, cb], [da, db], [K, K], [a, b])
    assert both["seen"].sum() > one["seen"].sum() and (both["seen"] | ~one["seen"]).all()
    assert not both["seen"].all()  # two narrow views leave parts of the workspace unseen
    assert (both["depth"][~both["seen"]] == 0).all()
    filled = heightmap_from_cameras([ca, cb], [da, db], [K, K], [a, b], fill=True)
    np.testing.assert_array_equal(filled["depth"][both["seen"]], both["depth"][both["seen"]])
    assert filled["seen"].sum() == both["seen"].sum() and (filled["color"].max(-1) > 0).all()
    # a view that measured nothing adds nothing
    empty = heightmap_from_cameras([ca, cb], [da, np.zeros_like(db)], [K, K], [a, b])
    np.testing.assert_array_equal(empty["seen"], one["seen"])


@pytest.mark.parametrize("bad, message", [
    (dict(intrinsics=[np.eye(2)]), "intrinsics must be a finite 3x3"),
    (dict(extrinsics=[np.full((4, 4), np.nan)]), "extrinsics must be a finite 4x4"),
    (dict(colors=[np.zeros((ROWS, COLS, 3), np.float32)]), "colour image must be uint8"),
    (dict(depths=[]), "one entry per view"),
])
def test_bad_camera_inputs_name_the_problem(bad, message):
    t = _down_camera(0.5, 0.0)
    color, depth = _render(t)
    args = dict(colors=[color], depths=[depth], intrinsics=[K], extrinsics=[t]) | bad
    with pytest.raises(ValueError, match=message):
        heightmap_from_cameras(**args)


@pytest.mark.parametrize("task", ["block-insertion", "stack-block-pyramid", "packing-boxes"])
def test_fused_realsense_views_match_the_orthographic_heightmap(task):
    from etn.env import EtnEnv

    ortho, fused = EtnEnv(task), EtnEnv(task, camera="fused")
    try:
        a, _ = ortho.reset(seed=1)
        b, _ = fused.reset(seed=1)
        assert fused.observation_space.contains(b) and fused.renderer != ortho.renderer
        seen = fused._last["seen"]
        close = np.abs(b["depth"] - a["depth"]) <= 0.005
        colour = np.abs(b["color"].astype(int) - a["color"].astype(int)).max(-1) <= 10
        objects = seen & (a["depth"] > 0.005)
        # measured: 90-92% of the cells seen; 98-99.5% of them within 5 mm, 97-99% within 10 of each rgb value
        assert seen.mean() > 0.85 and close[seen].mean() > 0.97 and colour[seen].mean() > 0.95
        assert objects.sum() > 200 and close[objects].mean() > 0.95
    finally:
        ortho.close()
        fused.close()


def test_depth_noise_is_drawn_from_the_episode_seed():
    from etn.env import EtnEnv

    env = EtnEnv("block-insertion", camera="fused", depth_noise=0.002)
    try:
        first, _ = env.reset(seed=3)
        again, _ = env.reset(seed=3)
        other, _ = env.reset(seed=5)
        np.testing.assert_array_equal(first["depth"], again["depth"])
        clean = EtnEnv("block-insertion", camera="fused")
        try:
            quiet, _ = clean.reset(seed=3)
        finally:
            clean.close()
        assert 0 < np.abs(first["depth"] - quiet["depth"]).mean() < 0.005
        assert not np.array_equal(first["depth"], other["depth"])
        assert "depth-noise-0.002m" in env.renderer
    finally:
        env.close()
    with pytest.raises(ValueError, match="camera must be one of orthographic, fused"):
        EtnEnv("block-insertion", camera="pinhole")
    with pytest.raises(ValueError, match="only with camera='fused'"):
        EtnEnv("block-insertion", depth_noise=0.01)


def test_the_readme_camera_example_runs_as_written(capsys):
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = readme.split("<!-- readme-cameras -->", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)
    scope["env"].close()
    assert "of the cells seen" in capsys.readouterr().out
    obs = scope["obs"]
    assert obs["color"].shape == (320, 160, 3) and obs["depth"].shape == (320, 160)
    from etn.policy import validate_observation

    validate_observation(obs)  # what the policy checks before acting
