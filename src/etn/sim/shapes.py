"""Procedural task shapes: blocks, the L block and its fixture, bowls, the stand, markers.

Every shape is a list of :class:`~etn.sim.objects.Box` / ``Cylinder`` parts built
with :func:`~etn.sim.objects.make_body`. A ``*_parts`` function returns the parts
and a function of the same name without the suffix builds the body and returns
its id. Positions ``xy`` rest the body's lowest part on the table.

Frames. ``world.pose(id)`` reports the body's centre-of-mass frame (PyBullet's
base inertial frame), which ``make_body`` puts at the parts' volume centroid.
Every *movable* shape here is laid out with its centroid at the body origin, so
its reported pose is the pose it was built at. Fixed shapes (fixtures, bowls,
stands, markers) never move; tasks keep their target poses analytically.
"""

from __future__ import annotations

import math

import numpy as np

from etn.sim.objects import Box, Cylinder, make_body

#: Named rgba colours (the Tableau-10 palette that Ravens' tasks use).
COLORS = {
    "blue": (78, 121, 167),
    "red": (255, 87, 89),
    "green": (89, 169, 79),
    "orange": (242, 142, 43),
    "yellow": (237, 201, 72),
    "purple": (176, 122, 161),
    "pink": (255, 157, 167),
    "cyan": (118, 183, 178),
    "brown": (156, 117, 95),
    "gray": (186, 176, 172),
}
COLORS = {k: tuple(c / 255.0 for c in v) + (1.0,) for k, v in COLORS.items()}
#: Material colours of Ravens' URDFs that are not in :data:`COLORS` (rgba, 0..1): the outer
#: tiles of its stands (``stacking/stand.urdf``, ``hanoi/stand.urdf``), the pure green of its
#: target outlines (``corner-template``, ``square-template``, ``zone.urdf``), the dark grey
#: of the kit silhouettes and the pallet's light wood (``pallet/pallet.urdf``).
LIGHT_BROWN = (0.918, 0.688, 0.559, 1.0)
DARK_BROWN = (0.306, 0.229, 0.186, 1.0)
MARK_GREEN = (0.0, 1.0, 0.0, 1.0)
DARK_GRAY = (0.2, 0.2, 0.2, 1.0)
PALLET_WOOD = (0.8706, 0.7216, 0.5294, 1.0)

# Dimensions are Ravens' (google-research/ravens, ravens/environments/assets/...): the
# source file of each is named beside it; docs/RAVENS-FACTS.md has the comparison.

#: Edge of the standard cube (m) (``stacking/block.urdf``).
BLOCK_SIZE = 0.04
#: L block: outer extent, arm width and height (m): two 8 x 3 x 4 cm boxes (``insertion/ell.urdf``).
ELL_EXTENT, ELL_ARM, ELL_HEIGHT = 0.08, 0.03, 0.04
#: Fixture: gap between the block and the slot's walls on each side, wall thickness (m):
#: walls 2 mm thick around a slot 4.8 cm wide (``insertion/fixture.urdf``).
FIXTURE_CLEARANCE, FIXTURE_WALL = 0.009, 0.002
#: Bowl: rim diameter, height, wall and floor thickness (m) (``bowl/bowl.urdf``, its mesh
#: scaled 1.25 x 1.25 x 0.25).
BOWL_DIAMETER, BOWL_HEIGHT, BOWL_WALL, BOWL_FLOOR = 0.114, 0.035, 0.006, 0.006
#: Pyramid stand: x, y, z extent (m): three 5 cm tiles along y (``stacking/stand.urdf``).
STAND_SIZE = (0.05, 0.15, 0.005)
#: The colours of a stand's three tiles, from -y to +y (``stacking/stand.urdf``, ``hanoi/stand.urdf``).
STAND_TILE_COLORS = (LIGHT_BROWN, COLORS["brown"], DARK_BROWN)


def rgba(color) -> tuple[float, float, float, float]:
    """A colour name from :data:`COLORS` or an rgba tuple."""
    return COLORS[color] if isinstance(color, str) else tuple(color)


def random_brown(rng) -> tuple[float, float, float, float]:
    """Ravens' cardboard colour (``ravens/tasks/task.py``): one shade s ~ U[0.5, 1.5) times
    brown, so every box keeps brown's hue."""
    s = float(rng.uniform(0.5, 1.5))
    return tuple(min(1.0, s * c) for c in COLORS["brown"][:3]) + (1.0,)


def tiled_body(world, tiles, position, yaw: float = 0.0) -> list[int]:
    """A fixed body of several colours: one static body per ``(parts, color)`` tile, all
    at the same pose (PyBullet draws one colour per body). Returns their ids."""
    if len(position) == 2:
        low = min(part.bottom for parts, _ in tiles for part in parts)
        position = (position[0], position[1], -low)
    return [make_body(world, parts, position, yaw=yaw, color=rgba(color), fixed=True) for parts, color in tiles]


# ------------------------------------------------------------------ blocks
def block(world, xy, yaw: float = 0.0, color="red", size: float = BLOCK_SIZE,
          mass: float = 0.1) -> int:
    """A movable cube of edge ``size`` (m)."""
    parts = [Box((size / 2,) * 3)]
    return make_body(world, parts, xy, yaw=yaw, mass=mass, color=rgba(color))


def box(world, xy, size, yaw: float = 0.0, color="brown", mass: float = 0.1) -> int:
    """A movable box of full extents ``size`` = (sx, sy, sz) (m)."""
    parts = [Box(tuple(float(s) / 2 for s in size))]
    return make_body(world, parts, xy, yaw=yaw, mass=mass, color=rgba(color))


# --------------------------------------------------------------- L block
def _ell_rects(extent: float, arm: float, grow: float = 0.0) -> list[tuple[float, float, float, float]]:
    """The L as two rectangles (x0, x1, y0, y1) with its inner corner at the origin's
    lower-left, grown by ``grow`` on every side: one arm along +x, one along +y."""
    g = grow
    return [(-g, extent + g, -g, arm + g), (-g, arm + g, arm + g, extent + g)]


def _ell_centroid(extent: float, arm: float) -> np.ndarray:
    rects = _ell_rects(extent, arm)
    areas = np.array([(x1 - x0) * (y1 - y0) for x0, x1, y0, y1 in rects])
    centres = np.array([((x0 + x1) / 2, (y0 + y1) / 2) for x0, x1, y0, y1 in rects])
    return (centres * areas[:, None]).sum(0) / areas.sum()


def _rect_parts(rects, height: float, origin) -> list[Box]:
    ox, oy = origin
    return [Box(((x1 - x0) / 2, (y1 - y0) / 2, height / 2),
                ((x0 + x1) / 2 - ox, (y0 + y1) / 2 - oy, height / 2)) for x0, x1, y0, y1 in rects]


def ell_parts(extent: float = ELL_EXTENT, arm: float = ELL_ARM, height: float = ELL_HEIGHT) -> list[Box]:
    """An L of ``extent`` x ``extent`` with arms ``arm`` wide, centred on its centroid."""
    return _rect_parts(_ell_rects(extent, arm), height, _ell_centroid(extent, arm))


def ell_block(world, xy, yaw: float = 0.0, color="red", mass: float = 0.1) -> int:
    """The block-insertion L block (0.08 x 0.08 x 0.04 m), origin at its centroid."""
    return make_body(world, ell_parts(), xy, yaw=yaw, mass=mass, color=rgba(color))


def ell_fixture_parts(extent: float = ELL_EXTENT, arm: float = ELL_ARM, height: float = ELL_HEIGHT,
                      clearance: float = FIXTURE_CLEARANCE, wall: float = FIXTURE_WALL) -> list[Box]:
    """Walls around an L-shaped slot that fits :func:`ell_parts` with ``clearance``.

    The slot has no floor (the block rests on the table). The body frame is the
    block's: a block at the fixture's pose sits exactly centred in the slot.
    """
    e, t, a, w = clearance, wall, extent, arm
    rects = [
        (-e - t, a + e + t, -e - t, -e),            # along the outside of the x arm
        (-e - t, -e, -e, a + e + t),                # along the outside of the y arm
        (a + e, a + e + t, -e, w + e),              # end of the x arm
        (w + e, a + e + t, w + e, w + e + t),       # inside of the x arm
        (w + e, w + e + t, w + e + t, a + e + t),   # inside of the y arm
        (-e, w + e, a + e, a + e + t),              # end of the y arm
    ]
    return _rect_parts(rects, height, _ell_centroid(extent, arm))


def ell_fixture(world, xy, yaw: float = 0.0, color="gray") -> int:
    """The fixed L slot of block-insertion; see :func:`ell_fixture_parts`."""
    return make_body(world, ell_fixture_parts(), xy, yaw=yaw, color=rgba(color), fixed=True)


# ------------------------------------------------------------------- bowl
def bowl_parts(diameter: float = BOWL_DIAMETER, height: float = BOWL_HEIGHT, wall: float = BOWL_WALL,
               floor: float = BOWL_FLOOR, segments: int = 12) -> list:
    """A round bowl: an octagonal floor (four crossed bands) and a ring of ``segments`` wall
    boxes reaching the rim (``diameter``) at ``height``. Ravens' bowl flares out from its
    base; this one is straight-walled, as its rim is what the camera sees from above (one
    body holds at most 16 parts, :data:`~etn.sim.objects.MAX_PARTS`, too few for a stepped
    flare). Boxes, not a cylinder: PyBullet shades a cylinder's cap unevenly."""
    r_mid = diameter / 2 - wall / 2
    # Each segment covers its arc plus a little, so the ring has no gaps.
    half_len = r_mid * math.tan(math.pi / segments) + wall / 2
    # The floor's corners lie in the wall, its edges within a millimetre of the wall's inner face.
    corner = diameter / 2 - wall / 2
    inradius, half_side = corner * math.cos(math.pi / 8), corner * math.sin(math.pi / 8)
    parts = [Box((inradius, half_side, floor / 2), (0.0, 0.0, floor / 2), yaw=k * math.pi / 4) for k in range(4)]
    for k in range(segments):
        phi = 2 * math.pi * k / segments
        parts.append(Box((wall / 2, half_len, height / 2),
                         (r_mid * math.cos(phi), r_mid * math.sin(phi), height / 2), yaw=phi))
    return parts


def bowl(world, xy, yaw: float = 0.0, color="green", fixed: bool = True, mass: float = 0.1) -> int:
    """A bowl 11.4 cm across its rim, 3.5 cm tall; ``fixed`` for goal bowls, movable for distractors."""
    return make_body(world, bowl_parts(), xy, yaw=yaw, mass=mass, color=rgba(color), fixed=fixed)


# ------------------------------------------------------------------ stand
def stand(world, xy, yaw: float = 0.0) -> list[int]:
    """The fixed stack-block-pyramid stand, 0.05 x 0.15 x 0.005 m: three 5 cm tiles along
    y coloured :data:`STAND_TILE_COLORS`. Returns the tiles' ids."""
    sx, sy, sz = STAND_SIZE
    tiles = [([Box((sx / 2, sy / 6, sz / 2), (0.0, (k - 1) * sy / 3, 0.0))], color)
             for k, color in enumerate(STAND_TILE_COLORS)]
    return tiled_body(world, tiles, xy, yaw)


# ----------------------------------------------------------------- marker
def corner_marker_parts(box_size, bar: float = 0.005, length: float = 0.05,
                        thickness: float = 0.001) -> list[Box]:
    """A flat L hugging the (+x, +y) corner of a box of ``box_size`` centred at the origin.

    Two bars ``bar`` wide run ``length`` along the box's +y and +x edges, just
    outside them, meeting at the corner (Ravens' ``corner/corner-template.urdf``: bars
    5.5 x 0.5 cm, i.e. 5 cm along each edge plus the corner).
    """
    hx, hy = box_size[0] / 2, box_size[1] / 2
    z = thickness / 2
    along_x = Box(((length + bar) / 2, bar / 2, z), (hx - length / 2 + bar / 2, hy + bar / 2, z))
    along_y = Box((bar / 2, (length + bar) / 2, z), (hx + bar / 2, hy - length / 2 + bar / 2, z))
    return [along_x, along_y]


def corner_marker(world, xy, box_size, yaw: float = 0.0, color=MARK_GREEN) -> int:
    """The align-box-corner marker: visual only (no collision), static.

    Its body frame is the pose a box of ``box_size`` has when aligned with it.
    """
    return make_body(world, corner_marker_parts(box_size), (xy[0], xy[1], 0.0), yaw=yaw,
                     color=rgba(color), collision=False)


# ------------------------------------------------------------------ rings
def ring_parts(outer: float, inner: float, height: float, segments: int = 12) -> list[Box]:
    """A flat ring (centred at the origin) of ``segments`` radial boxes: its hole is a
    regular polygon of inradius ``inner``, its rim one of inradius ``outer``."""
    half_width = outer * math.tan(math.pi / segments)  # covers the arc at the rim, no gaps
    r_mid, half_len = (outer + inner) / 2, (outer - inner) / 2
    return [Box((half_len, half_width, height / 2), (r_mid * math.cos(phi), r_mid * math.sin(phi), 0.0), yaw=phi)
            for phi in (2 * math.pi * k / segments for k in range(segments))]


# ------------------------------------------------------------ towers of hanoi
#: Peg spacing along the stand's y axis, peg radius and height above the base (m)
#: (``hanoi/stand.urdf``).
HANOI_PEG_SPACING, HANOI_PEG_RADIUS, HANOI_PEG_HEIGHT = 0.12, 0.005, 0.05
#: The stand's base plate: x, y, z extent (m): three 12 cm tiles along y.
HANOI_BASE = (0.12, 0.36, 0.01)
#: Disks, smallest first: rim radii (m); hole radius and thickness (m) (``hanoi/disk0-2``).
HANOI_DISK_RADII = (0.030, 0.035, 0.040)
HANOI_HOLE, HANOI_DISK_THICKNESS = 0.015, 0.010
#: Height (m) of the three feet under a disk's collision ring, and their distance from its centre.
HANOI_FOOT, HANOI_FOOT_RADIUS = 0.001, 0.022


def hanoi_peg_xy(k: int) -> tuple[float, float]:
    """(x, y) of peg ``k`` (0, 1, 2) in the stand's frame."""
    return 0.0, (k - 1) * HANOI_PEG_SPACING


def hanoi_stand_tiles() -> list[tuple[list, tuple]]:
    """The stand as ``(parts, rgba)`` tiles: the base plate's three tiles (centred at the
    origin, resting on z = 0) coloured :data:`STAND_TILE_COLORS`, with the three brown
    pegs on the middle (brown) tile's body."""
    bx, by, bz = HANOI_BASE
    tiles = [[Box((bx / 2, by / 6, bz / 2), (0.0, (k - 1) * by / 3, bz / 2))] for k in range(3)]
    for k in range(3):
        x, y = hanoi_peg_xy(k)
        tiles[1].append(Cylinder(HANOI_PEG_RADIUS, HANOI_PEG_HEIGHT, (x, y, bz + HANOI_PEG_HEIGHT / 2)))
    return list(zip(tiles, STAND_TILE_COLORS))


def hanoi_stand_parts() -> list:
    """The base plate (centred at the origin, resting on z = 0) and its three pegs."""
    return [part for parts, _ in hanoi_stand_tiles() for part in parts]


def hanoi_stand(world, xy, yaw: float = 0.0) -> list[int]:
    """The fixed towers-of-hanoi stand; see :func:`hanoi_stand_tiles`. Returns its bodies' ids."""
    return tiled_body(world, hanoi_stand_tiles(), (xy[0], xy[1], 0.0), yaw)


def hanoi_disk_parts(size: int, segments: int = 16) -> list[Box]:
    """Disk ``size`` (0 smallest .. 2 largest) as drawn: a ring of ``segments`` sides that
    slides onto a peg."""
    return ring_parts(HANOI_DISK_RADII[size], HANOI_HOLE, HANOI_DISK_THICKNESS, segments=segments)


def hanoi_disk_collision_parts(size: int, segments: int = 8) -> list[Box]:
    """Disk ``size``'s collision: an 8-sided ring standing on three feet.

    Why feet: a ring of boxes resting flat on another touches it with every pair of
    overlapping boxes, four points each (~180 contact points per pair of stacked disks,
    1.4 ms per step for a tower of three). Three 4 mm feet, ``HANOI_FOOT`` tall, at
    ``HANOI_FOOT_RADIUS`` from the centre (over every disk's annulus, between the hole and
    the smallest rim, and over the base plate) carry the disk instead: ~4x fewer
    contacts, a stable tripod, same thickness.
    """
    t, foot = HANOI_DISK_THICKNESS, HANOI_FOOT
    ring = [Box((b.half_extents[0], b.half_extents[1], b.half_extents[2] - foot / 2),
                (b.offset[0], b.offset[1], foot / 2), yaw=b.yaw)
            for b in ring_parts(HANOI_DISK_RADII[size], HANOI_HOLE, t, segments=segments)]
    feet = [Box((0.002, 0.002, foot / 2), (HANOI_FOOT_RADIUS * math.cos(a), HANOI_FOOT_RADIUS * math.sin(a),
                                          -t / 2 + foot / 2), yaw=a)
            for a in (2 * math.pi * k / 3 for k in range(3))]
    return ring + feet


def hanoi_disk(world, position, size: int, yaw: float = 0.0, color="red", mass: float = 0.1) -> int:
    """A movable disk centred at ``position`` (x, y, z); see :func:`hanoi_disk_collision_parts`."""
    return make_body(world, hanoi_disk_collision_parts(size), position, yaw=yaw, mass=mass, color=rgba(color),
                     visual_parts=hanoi_disk_parts(size))


# ------------------------------------------------------------------- rope
#: Rope: beads, collision box half-extent and drawn sphere radius (m), bead mass (kg).
ROPE_BEADS, BEAD_HALF, BEAD_RADIUS, BEAD_MASS = 20, 0.005, 0.0075, 0.1
#: Rope length (m) and bead spacing along it (Ravens: 2 * 0.005 * 20 * sqrt 2).
ROPE_LENGTH = 2 * BEAD_HALF * ROPE_BEADS * math.sqrt(2)
BEAD_SPACING = ROPE_LENGTH / ROPE_BEADS
#: Force limit (N) of the links between beads.
ROPE_LINK_FORCE = 100.0


def rope(world, base, direction=(0.0, 0.0, 1.0), end_color=(1.0, 1.0, 1.0, 1.0), color="red") -> list[int]:
    """A rope of :data:`ROPE_BEADS` beads from ``base`` (x, y, z) along ``direction``.

    Each bead is a rigid body (box collision, sphere drawn) so the suction picks
    single beads; neighbours are joined by point-to-point constraints halfway between
    them. The end beads are drawn ``end_color``, the others ``color``. Returns the ids.
    """
    p = world.p
    d = np.asarray(direction, dtype=np.float64)
    d /= np.linalg.norm(d)
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[BEAD_HALF] * 3)
    half = (BEAD_SPACING / 2 * d).tolist()
    beads = []
    for i in range(ROPE_BEADS):
        rgba_i = end_color if i in (0, ROPE_BEADS - 1) else rgba(color)
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=BEAD_RADIUS, rgbaColor=list(rgba_i),
                                  specularColor=[0, 0, 0])
        position = (np.asarray(base, dtype=np.float64) + i * BEAD_SPACING * d).tolist()
        bead = p.createMultiBody(BEAD_MASS, col, vis, basePosition=position)
        p.changeDynamics(bead, -1, lateralFriction=0.5)
        if beads:
            link = p.createConstraint(beads[-1], -1, bead, -1, p.JOINT_POINT2POINT, [0, 0, 0],
                                      parentFramePosition=half, childFramePosition=[-h for h in half])
            p.changeConstraint(link, maxForce=ROPE_LINK_FORCE)
        beads.append(world.add_body(bead, "rigid", extent=(2 * BEAD_HALF,) * 3))
    return beads


def square_outline_parts(side: float = ROPE_LENGTH, width: float = 0.01, thickness: float = 0.001) -> list[Box]:
    """Three sides of a square of ``side`` centred at the origin, open at +x: lines ``width``
    wide just inside the square's edge (Ravens' ``square/square-template.urdf``)."""
    h, z, m = side / 2, thickness / 2, side / 2 - width / 2
    return [Box((width / 2, h, z), (-m, 0.0, z)),
            Box((h, width / 2, z), (0.0, m, z)), Box((h, width / 2, z), (0.0, -m, z))]


def square_outline(world, xy, yaw: float = 0.0, color=MARK_GREEN) -> int:
    """The manipulating-rope target outline: visual only (no collision), static."""
    return make_body(world, square_outline_parts(), (xy[0], xy[1], 0.0), yaw=yaw, color=rgba(color),
                     collision=False)
