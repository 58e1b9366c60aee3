"""assembling-kits has Ravens' kit: its board, silhouettes, object colours and 20 shapes.

The facts are Ravens' (google-research/ravens: ravens/tasks/assembling_kits.py,
ravens/environments/assets/kitting/kit.urdf, object-template.urdf and 00.obj ... 19.obj,
scaled by 0.003 in x and y); docs/RAVENS-FACTS.md section 6 lists them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from tasks_helpers import build, inside, scene_world, self_overlap

from etn import geometry
from etn.sim import kit_shapes, shapes
from etn.sim.camera import render
from etn.sim.objects import Box
from etn.tasks import assembling_kits as kits
from etn.tasks import make_task
from etn.tasks.base import planar_pose

TWO_PI = 2 * math.pi
#: Ravens' 20 kit objects: index -> (shape, x x y extent of the OBJ's bounding box (cm), symmetry).
RAVENS_SHAPES = {
    0: ("letter R", (4.05, 5.67), TWO_PI),
    1: ("letter A", (4.99, 5.70), TWO_PI),
    2: ("triangle", (6.00, 6.00), TWO_PI / 3),
    3: ("square", (6.00, 6.00), math.pi / 2),
    4: ("plus", (6.00, 6.00), math.pi / 2),
    5: ("letter T", (6.00, 6.00), TWO_PI),
    6: ("rhombus", (7.50, 6.00), math.pi),
    7: ("pentagon", (5.72, 5.44), TWO_PI / 5),
    8: ("rectangle", (7.50, 4.50), math.pi),
    9: ("four lobes", (6.00, 6.00), math.pi / 2),
    10: ("star", (5.75, 6.05), TWO_PI / 5),
    11: ("circle", (6.00, 6.00), 0.0),
    12: ("letter G", (4.54, 5.82), TWO_PI),
    13: ("letter V", (4.70, 5.67), TWO_PI),
    14: ("letter E", (3.20, 5.67), TWO_PI),
    15: ("letter L", (6.00, 6.00), TWO_PI),
    16: ("ring", (6.00, 6.00), 0.0),
    17: ("hexagon", (5.20, 6.00), TWO_PI / 6),
    18: ("heart", (5.75, 5.28), TWO_PI),
    19: ("letter M", (5.40, 5.67), TWO_PI),
}
#: PyBullet keeps at most 16 shapes of a compound collision or visual shape.
PYBULLET_MAX_SHAPES = 16


@pytest.fixture(scope="module")
def world():
    w = scene_world()
    yield w
    w.close()


def _polar(parts, radius: float, degrees: float, centre=(0.0, 0.0)) -> bool:
    a = math.radians(degrees)
    pt = np.array([[centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a)]])
    return bool(inside(parts, pt)[0])


# ------------------------------------------------------------------ the 20 shapes
def test_shapes_have_ravens_extents_and_symmetries():
    assert len(kit_shapes.SHAPES) == 20 and kit_shapes.SPLITS == {"train": tuple(range(14)),
                                                                    "test": tuple(range(14, 20))}
    for k, (name, (sx, sy), symmetry) in RAVENS_SHAPES.items():
        ours, parts, our_symmetry = kit_shapes.shape(k)
        assert ours.replace("-", " ") == name.lower(), k
        assert our_symmetry == pytest.approx(symmetry), name
        assert np.array(kit_shapes.extent(parts)) == pytest.approx(np.array([sx, sy]) * 0.01, abs=0.0015), name
        assert all(isinstance(p, Box) and p.half_extents[2] * 2 == pytest.approx(kit_shapes.HEIGHT) for p in parts)
        assert len(parts) <= PYBULLET_MAX_SHAPES, name
    assert kit_shapes.HEIGHT == pytest.approx(0.02)  # 20 OBJ units x 0.001


def test_bounds_helper():
    box = Box((0.01, 0.02, 0.01), (0.005, 0.0, 0.0))
    assert kit_shapes.bounds([box]) == pytest.approx((-0.005, 0.015, -0.02, 0.02))
    turned = kit_shapes.bounds([Box((0.01, 0.01, 0.01), (0.0, 0.0, 0.0), math.pi / 4)])
    assert turned == pytest.approx((-0.01 * math.sqrt(2), 0.01 * math.sqrt(2)) * 2)


def test_shapes_map_onto_themselves_by_their_symmetry():
    for name, parts, symmetry in kit_shapes.SHAPES:
        if symmetry == 0:  # round
            assert min(self_overlap(parts, a, samples=201) for a in np.linspace(0.1, 3.0, 7)) > 0.93, name
        elif name == "triangle":  # Ravens declares its isosceles 6 x 6 cm triangle 2 pi / 3 symmetric
            assert self_overlap(parts, symmetry, samples=201) < 0.8
            mirrored = [Box(p.half_extents, (-p.offset[0], p.offset[1], 0.0), -p.yaw) for p in parts]
            g = np.linspace(-0.05, 0.05, 201)
            pts = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
            assert (inside(parts, pts) == inside(mirrored, pts)).mean() > 0.999  # symmetric about x = 0
        else:
            assert self_overlap(parts, symmetry, samples=201) > 0.97, name
            assert self_overlap(parts, symmetry / 2, samples=201) < 0.93, name


def test_shape_details():
    shape = {name: parts for name, parts, _ in kit_shapes.SHAPES}

    def top_width(parts, y):  # width of the outline along the row at height y above its bottom
        x0, x1, y0, _ = kit_shapes.bounds(parts)
        xs = np.linspace(x0, x1, 2001)
        return np.count_nonzero(inside(parts, np.stack([xs, np.full_like(xs, y0 + y)], -1))) * (x1 - x0) / 2000

    tri = shape["triangle"]
    assert 0.056 < top_width(tri, 0.0585) <= 0.06  # the 6 cm base at +y
    assert top_width(tri, 0.002) < 0.005  # the apex at -y
    assert top_width(shape["plus"], 0.03) == pytest.approx(0.06, abs=1e-3)
    assert top_width(shape["plus"], 0.005) == pytest.approx(0.03, abs=1e-3)  # 3 cm bars
    assert top_width(shape["letter-t"], 0.03) == pytest.approx(0.018, abs=1e-3)  # 1.8 cm bars
    assert top_width(shape["letter-l"], 0.03) == pytest.approx(0.018, abs=1e-3)
    ring = shape["ring"]  # outer r 3.0, hole r 1.27
    assert not any(_polar(ring, 0.012, a) for a in range(0, 360, 10))
    assert all(_polar(ring, r, a) for r in (0.0135, 0.02, 0.0295) for a in range(0, 360, 10))
    circle = shape["circle"]
    assert all(_polar(circle, r, a) for r in (0.0, 0.015, 0.0295) for a in range(0, 360, 10))
    assert not any(_polar(circle, 0.0315, a) for a in range(0, 360, 10))
    lobes = shape["four-lobes"]  # radius 3.0 at the lobes, 2.12 between them
    assert all(_polar(lobes, 0.0295, a) for a in (0, 90, 180, 270))
    assert not any(_polar(lobes, 0.0235, a) for a in (45, 135, 225, 315))
    assert all(_polar(lobes, 0.0195, a) for a in (45, 135, 225, 315))
    hexagon = shape["hexagon"]  # circumradius 3.0, corners at +-y
    assert all(_polar(hexagon, 0.0295, a) for a in range(30, 360, 60))
    star = shape["star"]  # 5 tips
    tips = [a for a in range(0, 360, 2) if _polar(star, 0.027, a)]
    assert len(tips) > 5 and len({round(a / 72) % 5 for a in np.array(tips) - 180}) == 5
    assert not _polar(star, 0.027, 180 + 36) and _polar(star, 0.027, 180)
    for letter in ("letter-e", "letter-m", "letter-a", "letter-r", "letter-v", "letter-g"):
        parts = shape[letter]  # strokes about 1.2 cm wide: 1 cm-plus inside spots to pick at
        g = np.linspace(-0.04, 0.04, 321)
        pts = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
        filled = inside(parts, pts).mean() * 0.08 ** 2
        x0, x1, y0, y1 = kit_shapes.bounds(parts)
        assert 0.3 < filled / ((x1 - x0) * (y1 - y0)) < 0.75, letter


def test_shapes_fit_the_board_apart():
    assert max(kit_shapes.outline_radius(p) for _, p, _ in kit_shapes.SHAPES) <= kit_shapes.MAX_RADIUS <= 0.045
    slots = np.array(kits.SLOTS)
    gaps = np.hypot(*(slots[:, None] - slots[None]).transpose(2, 0, 1))
    assert gaps[~np.eye(5, dtype=bool)].min() >= 2 * kit_shapes.MAX_RADIUS - 1e-9  # apart at any rotation
    half = np.array(kits.KIT_SIZE[:2]) / 2
    assert (np.abs(slots) + kit_shapes.MAX_RADIUS <= half).all()  # on the board


# ------------------------------------------------------------------ the kit
def test_kit_constants_are_ravens():
    assert kits.KIT_SIZE == pytest.approx((0.28, 0.2, 0.005))
    assert kits.KIT_COLOR == "brown"
    assert kits.SILHOUETTE_THICKNESS == pytest.approx(0.002)
    assert kits.KIT_SIZE[2] + kits.SILHOUETTE_PROUD == pytest.approx(0.0059)  # top at world z 0.0059
    assert kits.KIT_SIZE[2] + kits.SILHOUETTE_PROUD - kits.SILHOUETTE_THICKNESS == pytest.approx(0.0039)
    assert kits.SILHOUETTE_RGBA == (0.2, 0.2, 0.2, 1.0)
    assert kits.OBJECT_COLORS == ("purple", "blue", "green", "yellow", "red")
    assert kits.SLOTS == ((-0.09, 0.045), (0.0, 0.045), (0.09, 0.045), (-0.045, -0.045), (0.045, -0.045))


def _rgba(world, body) -> tuple:
    return tuple(np.round(world.p.getVisualShapeData(body)[0][7], 4))


@pytest.mark.parametrize("mode, seed", [("train", 9), ("test", 3)])
def test_kit_scene_board_silhouettes_and_object_colours(world, mode, seed):
    task = make_task("assembling-kits")
    task.mode = mode
    build(world, task, seed)
    p = world.p
    lo, hi = p.getAABB(task.kit)
    assert hi[2] == pytest.approx(0.005, abs=2e-4) and lo[2] == pytest.approx(0.0, abs=2e-4)
    board = p.getVisualShapeData(task.kit)[0]
    assert board[3] == pytest.approx((0.28, 0.2, 0.005))
    assert _rgba(world, task.kit) == tuple(np.round(shapes.COLORS["brown"], 4))
    assert p.getDynamicsInfo(task.kit, -1)[0] == 0.0  # fixed
    goal = task.goals[0]
    assert len(task.silhouettes) == 5
    for slot, (sil, body, k) in enumerate(zip(task.silhouettes, goal.objects, task.shape_indices)):
        visuals = p.getVisualShapeData(sil)
        assert len(visuals) == len(kit_shapes.shape(k)[1])
        assert {round(v[3][2], 6) for v in visuals} == {0.002}
        assert _rgba(world, sil) == (0.2, 0.2, 0.2, 1.0)
        assert p.getBasePositionAndOrientation(sil)[0][2] == pytest.approx(0.0049)  # z 0.0039 ... 0.0059
        assert sil not in world.rigid_ids
        assert _rgba(world, body) == tuple(np.round(shapes.COLORS[kits.OBJECT_COLORS[slot]], 4))
        assert planar_pose(world, sil)[:2] == pytest.approx(goal.targets[slot][:2], abs=1e-6)
        assert p.getAABB(body)[1][2] - p.getAABB(body)[0][2] == pytest.approx(0.02, abs=1e-3)
    # The camera sees the silhouettes 0.9 mm proud of the board, in dark grey on brown.
    view = render(world)
    seg, depth, color = view["segmentation"], view["depth"], view["color"]
    for sil in task.silhouettes:
        cells = seg == sil
        assert cells.sum() > 50
        assert np.median(depth[cells]) == pytest.approx(0.0059, abs=3e-4)
        assert (np.median(color[cells], axis=0) == np.round(np.array([0.2] * 3) * 255)).all()
    board_cells = seg == task.kit
    assert np.median(depth[board_cells]) == pytest.approx(0.005, abs=3e-4)
    assert np.abs(np.median(color[board_cells], axis=0) - np.array(shapes.COLORS["brown"][:3]) * 255).max() <= 1
    u, v = geometry.world_to_pixel(planar_pose(world, task.kit)[:2])
    assert seg[u, v] in (task.kit, *task.silhouettes)
