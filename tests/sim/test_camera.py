"""Heightmap camera: conventions of etn.geometry, exact heights, clipping, speed."""

import time

import numpy as np
import pytest

from etn import geometry
from etn.sim import World, box, render
from etn.sim.camera import TABLE_RGB


@pytest.fixture(scope="module")
def world():
    w = World(effector=None)
    yield w
    w.close()


def _cell_centres():
    u, v = np.meshgrid(np.arange(320), np.arange(160), indexing="ij")
    x = geometry.BOUNDS[0, 0] + (v + 0.5) * geometry.PIXEL_SIZE
    y = geometry.BOUNDS[1, 0] + (u + 0.5) * geometry.PIXEL_SIZE
    return x, y


@pytest.mark.parametrize("x, y, hx, hy", [(0.4, 0.2, 0.02, 0.02), (0.3013, -0.4471, 0.0123, 0.031),
                                          (0.7, 0.45, 0.03, 0.01)])
def test_box_appears_at_its_cells_with_exact_height(world, x, y, hx, hy):
    world.reset()
    b = box(world, (hx, hy, 0.02), (x, y), color=(1, 0, 0, 1))
    assert world.settle()
    obs = render(world)
    assert obs["color"].shape == (320, 160, 3) and obs["color"].dtype == np.uint8
    assert obs["depth"].shape == (320, 160) and obs["depth"].dtype == np.float32
    assert obs["segmentation"].shape == (320, 160) and obs["segmentation"].dtype == np.int32
    pos, _ = world.pose(b)
    cx, cy = _cell_centres()
    # each cell keeps the highest of its 2 x 2 samples, at its centre +- a quarter cell
    reach = geometry.PIXEL_SIZE / 4
    expected = (np.abs(cx - pos[0]) < hx + reach) & (np.abs(cy - pos[1]) < hy + reach)
    mask = obs["segmentation"] == b
    assert (mask != expected).sum() == 0  # exactly the cells one of whose samples the box covers
    assert mask[geometry.world_to_pixel((x, y))]
    np.testing.assert_allclose(obs["depth"][mask], 0.04, atol=1e-3)
    assert np.all(obs["depth"][~mask] == 0.0)  # the table reads 0
    red = obs["color"][mask].astype(int)
    assert np.all(np.abs(red - [255, 0, 0]) <= 2)
    assert np.all(obs["color"][~mask] == TABLE_RGB)
    assert np.all(obs["segmentation"][~mask] == -1)


def test_heights_of_stacked_and_tall_objects(world):
    world.reset()
    box(world, (0.05, 0.05, 0.05), (0.5, 0.0, 0.05), fixed=True)
    box(world, (0.03, 0.03, 0.135), (0.5, 0.3, 0.135), fixed=True)  # top at 0.27: seen
    box(world, (0.03, 0.03, 0.145), (0.5, -0.3, 0.145), fixed=True)  # top at 0.29: above the near plane
    d = render(world)["depth"]
    assert abs(d[geometry.world_to_pixel((0.5, 0.0))] - 0.1) < 1e-4
    assert abs(d[geometry.world_to_pixel((0.5, 0.3))] - 0.27) < 1e-4
    assert d[geometry.world_to_pixel((0.5, -0.3))] == 0.0


def test_robot_is_not_seen_and_render_is_fast():
    w = World()
    try:
        obs = render(w)
        assert obs["depth"].max() == 0.0 and np.all(obs["segmentation"] == -1)
        start = time.perf_counter()
        for _ in range(10):
            render(w)
        assert (time.perf_counter() - start) / 10 < 0.05
    finally:
        w.close()


def test_thin_walls_show_in_every_cell_they_cross(world):
    """A 2 mm wall (block-insertion's fixture) on a cell boundary lies between two cell
    centres: sampled at the centres it vanishes; the default 2 x 2 samples see it in every row."""
    from etn.sim.camera import HeightmapCamera

    world.reset()
    x = geometry.BOUNDS[0, 0] + 50 * geometry.PIXEL_SIZE  # the boundary between columns 49 and 50
    box(world, (0.001, 0.1, 0.02), (x, 0.0, 0.02), fixed=True)
    rows = slice(*sorted(geometry.world_to_pixel((x, y))[0] for y in (-0.09, 0.09)))
    centres = HeightmapCamera(supersample=1).render(world)["depth"][rows]
    samples = HeightmapCamera().render(world)["depth"][rows]
    assert (centres > 0).sum() == 0
    assert ((samples > 0.039).sum(axis=1) >= 1).all() and (samples[:, 49:51] > 0.039).all()
    with pytest.raises(ValueError, match="supersample"):
        HeightmapCamera(supersample=0)
