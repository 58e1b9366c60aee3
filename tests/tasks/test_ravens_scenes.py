"""The Ravens-10 scenes have Ravens' dimensions, heights and material colours.

The facts are Ravens' (google-research/ravens: its URDFs under
ravens/environments/assets/ and its task files; docs/RAVENS-FACTS.md lists them with
their sources). Each test checks the shapes' numbers and, where a number is what the
camera sees, the rendered heightmap of a built scene. assembling-kits: test_ravens_kits.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from tasks_helpers import build, scene_world

from etn import geometry
from etn.sim import shapes
from etn.sim.camera import render
from etn.sim.objects import Box, Cylinder
from etn.tasks import make_task
from etn.tasks import packing_boxes as packing
from etn.tasks import palletizing_boxes as pallet
from etn.tasks import sweeping_piles as sweeping
from etn.tasks.place_red_in_green import PALETTE

CELL = geometry.PIXEL_SIZE


@pytest.fixture(scope="module")
def world():
    w = scene_world()
    yield w
    w.close()


def extent(parts) -> np.ndarray:
    """(x0, x1, y0, y1, z0, z1) of the axis-aligned box around ``parts`` (m)."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for p in parts:
        if isinstance(p, Cylinder):
            r = np.array([p.radius, p.radius, p.height / 2])
        else:
            c, s = abs(math.cos(p.yaw)), abs(math.sin(p.yaw))
            hx, hy, hz = p.half_extents
            r = np.array([c * hx + s * hy, s * hx + c * hy, hz])
        lo, hi = np.minimum(lo, np.asarray(p.offset) - r), np.maximum(hi, np.asarray(p.offset) + r)
    return np.array([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]])


def color_of(world, body) -> tuple:
    return tuple(np.round(world.p.getVisualShapeData(body)[0][7], 4))


def colors_in(world, ids) -> list[tuple]:
    return [color_of(world, b) for b in ids]


def rounded(rgba) -> tuple:
    return tuple(np.round(rgba, 4))


def is_brown_shade(rgba) -> bool:
    """Ravens' random brown: s times brown for one s in [0.5, 1.5)."""
    brown = np.asarray(shapes.COLORS["brown"][:3])
    s = np.asarray(rgba[:3]) / brown
    return bool(np.allclose(s, s[0], atol=1e-3) and 0.5 - 1e-6 <= s[0] < 1.5)


def test_block_insertion_ell_and_fixture(world):
    x0, x1, y0, y1, z0, z1 = extent(shapes.ell_parts())
    assert (x1 - x0, y1 - y0, z1 - z0) == pytest.approx((0.08, 0.08, 0.04))  # ell.urdf: two 8 x 3 x 4 cm boxes
    arms = sorted(b.half_extents[1] * 2 for b in shapes.ell_parts())
    assert arms[0] == pytest.approx(0.03)
    walls = shapes.ell_fixture_parts()
    assert {round(2 * min(b.half_extents[:2]), 6) for b in walls} == {0.002}  # fixture.urdf: 2 mm walls
    assert {round(2 * b.half_extents[2], 6) for b in walls} == {0.04}
    # the slot is 4.8 cm wide around a 3 cm arm: 9 mm on each side
    assert 2 * shapes.FIXTURE_CLEARANCE + shapes.ELL_ARM == pytest.approx(0.048)
    task = make_task("block-insertion")
    build(world, task, 0)
    block = task.goals[0].objects[0]
    fixture = [b for b in world.fixed_ids if b != world.ground_id][0]
    assert color_of(world, block) == rounded(shapes.COLORS["red"])
    assert color_of(world, fixture) == rounded(shapes.COLORS["gray"])
    seg = render(world)["segmentation"]
    # Ravens' heightmap: ~460 cells of block, ~250 of fixture walls
    assert 400 <= (seg == block).sum() <= 480
    assert 130 <= (seg == fixture).sum() <= 280


def test_place_red_in_green_bowl_and_distractor_colours(world):
    parts = shapes.bowl_parts()
    x0, x1, y0, y1, z0, z1 = extent(parts)
    # bowl.urdf: 11.4 cm across the rim (its collision box 11.5 x 11.8 cm), 3.5 cm tall
    assert x1 - x0 == pytest.approx(0.115, abs=2e-3) and z1 - z0 == pytest.approx(0.035)
    task = make_task("place-red-in-green")
    build(world, task, 3)
    view = render(world)
    bowl = task.goals[0].targets[0]
    u, v = geometry.world_to_pixel(bowl[:2])
    patch = view["depth"][u - 25:u + 26, v - 25:v + 26]
    assert patch.max() == pytest.approx(0.035, abs=2e-3)
    assert view["depth"][u, v] == pytest.approx(shapes.BOWL_FLOOR, abs=1e-3)
    # distractor k takes colour k of Ravens' palette without red (blocks) / green (bowls)
    goal_ids = set(task.goals[0].objects)
    distractors = [b for b in world.rigid_ids if b not in goal_ids]
    assert distractors
    for color in colors_in(world, distractors):
        assert color in {rounded(shapes.COLORS[c]) for c in PALETTE}
    assert PALETTE == ("blue", "red", "green", "orange", "yellow", "purple", "pink", "cyan", "brown", "gray")


def test_align_box_corner_marker_and_box_colour(world):
    bars = shapes.corner_marker_parts((0.1, 0.06, 0.03))
    assert sorted(round(2 * max(b.half_extents[:2]), 6) for b in bars) == [0.055, 0.055]  # corner-template
    assert {round(2 * min(b.half_extents[:2]), 6) for b in bars} == {0.005}
    task = make_task("align-box-corner")
    for seed in range(3):
        build(world, task, seed)
        box = task.goals[0].objects[0]
        assert is_brown_shade(color_of(world, box))
        marker = [b for b in world.fixed_ids if b != world.ground_id]
        assert colors_in(world, marker) == [rounded(shapes.MARK_GREEN)]


def test_stack_block_pyramid_stand_tiles(world):
    task = make_task("stack-block-pyramid")
    build(world, task, 0)
    tiles = [b for b in world.fixed_ids if b != world.ground_id]
    assert colors_in(world, tiles) == [rounded(c) for c in (shapes.LIGHT_BROWN, shapes.COLORS["brown"],
                                                            shapes.DARK_BROWN)]
    assert shapes.STAND_SIZE == (0.05, 0.15, 0.005)
    blocks = task.goals[0].objects + task.goals[1].objects + task.goals[2].objects
    assert colors_in(world, blocks) == [rounded(shapes.COLORS[c])
                                        for c in ("purple", "blue", "green", "yellow", "orange", "red")]


def test_towers_of_hanoi_stand_and_disks(world):
    assert shapes.HANOI_BASE == (0.12, 0.36, 0.01)
    assert shapes.HANOI_DISK_RADII == (0.030, 0.035, 0.040)  # hanoi/disk0-2: 1 cm thick, 1.5 cm hole
    assert (shapes.HANOI_HOLE, shapes.HANOI_DISK_THICKNESS) == (0.015, 0.010)
    for size, rim in enumerate(shapes.HANOI_DISK_RADII):
        x0, x1, _, _, z0, z1 = extent(shapes.hanoi_disk_parts(size))
        assert rim <= (x1 - x0) / 2 <= rim / math.cos(math.pi / 16) + 1e-9 and z1 - z0 == pytest.approx(0.01)
    task = make_task("towers-of-hanoi")
    build(world, task, 0)
    assert colors_in(world, task.disks) == [rounded(shapes.COLORS[c]) for c in ("red", "yellow", "green")]
    stand = [b for b in world.fixed_ids if b != world.ground_id]
    assert colors_in(world, stand) == [rounded(c) for c in (shapes.LIGHT_BROWN, shapes.COLORS["brown"],
                                                            shapes.DARK_BROWN)]
    depth = render(world)["depth"]
    # pegs 5 cm above the 1 cm plate; three 1 cm disks on peg 0
    assert depth.max() == pytest.approx(0.06, abs=2e-3)
    top = world.pose(task.disks[0])[0][2] + shapes.HANOI_DISK_THICKNESS / 2  # the smallest, on top
    assert top == pytest.approx(0.01 + 3 * 0.01, abs=2e-3)


def test_packing_boxes_container_and_boxes(world):
    assert (packing.WALL, packing.HEIGHT, packing.INSET) == (0.002, 0.05, 0.01)  # container-template
    walls = packing.container_parts(0.2, 0.1)[1:]
    assert {round(2 * min(b.half_extents[:2]), 6) for b in walls} == {0.002}
    assert sorted({round(abs(b.offset[i]), 6) for b in walls for i in (0, 1)} - {0.0}) == [0.05, 0.1]
    task = make_task("packing-boxes")
    for seed in range(3):
        build(world, task, seed)
        goal = task.goals[0]
        dim = np.asarray(goal.zone_size)
        for box in goal.objects:
            size = np.asarray(task.sizes[box])
            assert size[2] == pytest.approx(0.05)
            assert (size[:2] >= min(0.045, *(dim - 2 * packing.INSET)) - 1e-9).all()
            assert (size[:2] <= dim - 2 * packing.INSET + 1e-9).all()


def test_palletizing_pallet_and_boxes(world):
    task = make_task("palletizing-boxes")
    build(world, task, 0)
    pallet_id = [b for b in world.fixed_ids if b != world.ground_id][0]
    assert color_of(world, pallet_id) == rounded(shapes.PALLET_WOOD)
    depth = render(world)["depth"]
    u, v = geometry.world_to_pixel(pallet.PALLET_POSE[:2])  # over the middle top board
    assert depth[u, v] == pytest.approx(0.03875, abs=1e-3)  # pallet.urdf: 0.30 x 0.25 x 0.0375, top at 0.039
    _, _, y0, y1, _, _ = extent(pallet.pallet_visual_parts())
    assert y1 - y0 == pytest.approx(0.25)
    for box in task.boxes:
        assert is_brown_shade(color_of(world, box))
    first = pallet.stack_slots()[:6]  # layer 0: the boxes' long sides along y
    assert {round(s[3], 6) for s in first} == {round(math.pi / 2, 6)}
    assert len({round(s[1], 6) for s in first}) == 2 and len({round(s[0], 6) for s in first}) == 3


def test_manipulating_rope_outline_and_beads(world):
    side = shapes.ROPE_LENGTH
    lines = shapes.square_outline_parts()
    assert {round(2 * min(b.half_extents[:2]), 6) for b in lines} == {0.01}  # square-template: 1 cm lines
    x0, x1, y0, y1, _, _ = extent(lines)
    assert (x1 - x0, y1 - y0) == pytest.approx((side, side))  # inside the square's edge
    task = make_task("manipulating-rope")
    build(world, task, 0)
    beads = task.goals[0].objects
    assert colors_in(world, [beads[0], beads[-1]]) == [(1.0, 1.0, 1.0, 1.0)] * 2
    assert set(colors_in(world, beads[1:-1])) == {rounded(shapes.COLORS["red"])}
    outline = [b for b in world.fixed_ids if b != world.ground_id]
    assert colors_in(world, outline) == [rounded(shapes.MARK_GREEN)]


def test_sweeping_piles_cubes_and_zone(world):
    bars = sweeping.zone_outline_parts()
    assert {round(2 * min(b.half_extents[:2]), 6) for b in bars} == {0.006}  # zone.urdf: a 6 mm band
    x0, x1, y0, y1, _, _ = extent(bars)
    assert (x1 - x0, y1 - y0) == pytest.approx((0.12, 0.12))
    task = make_task("sweeping-piles")
    build(world, task, 0)
    view = render(world)
    cubes = task.goals[0].objects
    u, v = geometry.world_to_pixel(world.pose(cubes[0])[0][:2])
    assert tuple(view["color"][u, v]) == pytest.approx(tuple(np.round(np.asarray(shapes.COLORS["red"][:3]) * 255)),
                                                       abs=2)
    zone = [b for b in world.fixed_ids if b != world.ground_id]
    assert colors_in(world, zone) == [rounded(shapes.MARK_GREEN)]
    assert isinstance(bars[0], Box)
