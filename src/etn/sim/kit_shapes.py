"""The 20 shapes of assembling-kits, after Ravens' kit objects: flat outlines made of boxes.

Ravens (google-research/ravens) loads ``ravens/environments/assets/kitting/00.obj`` ...
``19.obj`` (scaled by 0.003 in x and y and 0.001 in z, so 2 cm tall and about 6 x 6 cm)
with the symmetries listed in ``ravens/tasks/assembling_kits.py``. :data:`SHAPES` has the
same shapes at the same indices, sizes (the x x y extent of each OBJ, see
``docs/RAVENS-FACTS.md`` section 6) and symmetries, built procedurally (no Ravens asset is
used): letters R, A, G, V, E, M and L/T from strokes, polygons, a star, discs, a ring, a
four-lobed shape and a heart.

Each shape is a list of :class:`~etn.sim.objects.Box` parts of height :data:`HEIGHT`
(no cylinders: PyBullet draws their caps unevenly shaded), centred at z = 0 and, in
xy, on the body's centre of mass as :func:`~etn.sim.objects.make_body` computes it
(the volume-weighted mean of the part offsets), so a body built at a pose reports
exactly that pose. (Ravens' frame is the OBJ's bounding-box centre instead; the two
differ only for shapes that are not centrally symmetric.) Every shape fits in a circle
of radius :data:`MAX_RADIUS` about that centre, so five of them fit the kit board 9 cm
apart at any rotation. Curved outlines are polygons (discs: circumscribed 12- or 16-gons,
arcs: polylines); slanted edges are exact, acute corners lose about a millimetre.

:data:`SHAPES` lists ``(name, parts, symmetry)``: the symmetry is the yaw period
Ravens declares for the shape (2 pi: none; 0: round, the rotation is ignored). Ravens
declares its triangle (an isosceles one, 6 cm base and 6 cm tall) 2 pi / 3 symmetric;
we keep that, as the task's reward and oracle depend on it. Shapes 0-13 are the
training shapes, 14-19 the test shapes (Ravens' split).
"""

from __future__ import annotations

import math

import numpy as np

from etn.sim.objects import Box, Cylinder, part_corners

#: Extrusion height of every shape (m); Ravens: 20 OBJ units x scale 0.001.
HEIGHT = 0.02
#: Every shape lies within this radius of its centre (m): the letter L needs 0.0442, the
#: 7.5 x 4.5 cm rectangle 0.0437.
MAX_RADIUS = 0.045
#: Stroke width of the letters R, A, G, V, E, M (m).
STROKE = 0.012
#: Bar width of the letters L and T (m), as Ravens' 15.obj and 05.obj.
BAR = 0.018
#: Slab thickness of :func:`convex` fills (m).
FILL_STEP = 0.005
#: How far short of an acute corner of a :func:`convex` fill its boxes end (m).
TIP_LOSS = 0.0005
TWO_PI = 2 * math.pi
CM = 0.01


def _moved(part, dx: float, dy: float):
    x, y, z = part.offset
    if isinstance(part, Box):
        return Box(part.half_extents, (x + dx, y + dy, z), part.yaw)
    return Cylinder(part.radius, part.height, (x + dx, y + dy, z), part.yaw)


def moved(parts, dx: float, dy: float) -> list:
    """``parts`` shifted by (dx, dy) (m)."""
    return [_moved(p, dx, dy) for p in parts]


def centred(parts) -> list:
    """``parts`` shifted so that make_body's centre of mass lies at the origin."""
    volumes = np.array([p.volume for p in parts])
    com = (np.array([p.offset for p in parts]) * volumes[:, None]).sum(0) / volumes.sum()
    return moved(parts, -com[0], -com[1])


def _box(cx: float, cy: float, hx: float, hy: float, yaw: float = 0.0) -> Box:
    return Box((hx, hy, HEIGHT / 2), (cx, cy, 0.0), yaw)


def rects(*boxes) -> list[Box]:
    """Boxes from rectangles ``(x0, x1, y0, y1)`` (m), then centred."""
    return centred(_rects(*boxes))


def _rects(*boxes) -> list[Box]:
    return [_box((x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2) for x0, x1, y0, y1 in boxes]


def polygon(n: int, radius: float, phase: float = 0.0) -> list[Box]:
    """A regular ``n``-gon (n >= 4) of circumradius ``radius`` as a union of boxes.

    Even n: n/2 bands, each between two opposite edges. Odd n: n boxes, each from the
    centre to one edge (its inner corners lie inside the inscribed circle for n >= 4).
    Edge k's outward normal points along ``phase + 2 pi k / n``.
    """
    inradius, half_side = radius * math.cos(math.pi / n), radius * math.sin(math.pi / n)
    if n % 2 == 0:
        return [Box((inradius, half_side, HEIGHT / 2), (0.0, 0.0, 0.0), phase + 2 * math.pi * k / n)
                for k in range(n // 2)]
    return [Box((inradius / 2, half_side, HEIGHT / 2),
                (inradius / 2 * math.cos(a), inradius / 2 * math.sin(a), 0.0), a)
            for a in (phase + 2 * math.pi * k / n for k in range(n))]


def disc(radius: float, centre=(0.0, 0.0), n: int = 16) -> list[Box]:
    """A disc of ``radius`` as its circumscribed ``n``-gon (n a multiple of 4: flat
    edges face +-x and +-y, so the extent is exactly 2 ``radius`` both ways)."""
    return moved(polygon(n, radius / math.cos(math.pi / n)), *centre)


def ring(outer: float, inner: float, segments: int = 12) -> list[Box]:
    """A flat ring: ``segments`` radial boxes between inradii ``inner`` and ``outer``."""
    half_width = outer * math.tan(math.pi / segments)
    mid, half_len = (outer + inner) / 2, (outer - inner) / 2
    return [Box((half_len, half_width, HEIGHT / 2), (mid * math.cos(a), mid * math.sin(a), 0.0), a)
            for a in (2 * math.pi * k / segments for k in range(segments))]


# ------------------------------------------------------------------ convex polygons
def _ccw(vertices) -> np.ndarray:
    v = np.asarray(vertices, dtype=float)
    area = 0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
    return v if area > 0 else v[::-1]


def _chord(v: np.ndarray, origin, direction) -> tuple[float, float]:
    """The interval of t with ``origin + t direction`` inside the convex CCW polygon ``v``."""
    lo, hi = -math.inf, math.inf
    o, d = np.asarray(origin, float), np.asarray(direction, float)
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        e = b - a
        m = np.array([-e[1], e[0]]) / np.hypot(*e)  # inward normal
        c, k = float(m @ (o - a)), float(m @ d)
        if abs(k) < 1e-12:
            if c < -1e-12:
                return 0.0, -1.0
        elif k > 0:
            lo = max(lo, -c / k)
        else:
            hi = min(hi, -c / k)
    return lo, hi


def convex(vertices, step: float = FILL_STEP, along: float | None = None) -> list[Box]:
    """A convex polygon (vertices (x, y) in m, either order) as a union of boxes inside it.

    Slabs at most ``step`` thick, parallel to direction ``along`` (radians; default: the
    longest edge), each as long as the polygon is at both its faces; every edge not
    parallel to the slabs gets a box flush with it, one slab deep, to hide the slabs'
    staircase; every acute corner gets a thin box along its bisector, so the corner loses
    :data:`TIP_LOSS` only. The outline is exact along the edges.
    """
    v = _ccw(vertices)
    edges = np.roll(v, -1, axis=0) - v
    if along is None:
        k = int(np.argmax(np.hypot(edges[:, 0], edges[:, 1])))
        along = math.atan2(edges[k, 1], edges[k, 0])
    u = np.array([math.cos(along), math.sin(along)])
    n = np.array([-u[1], u[0]])
    proj = v @ n
    n0, n1 = proj.min(), proj.max()
    count = max(1, math.ceil((n1 - n0) / step - 1e-9))
    t = (n1 - n0) / count
    parts = []
    for i in range(count):
        faces = [_chord(v, (n0 + (i + j) * t + (1e-9 if j == 0 else -1e-9)) * n, u) for j in (0, 1)]
        lo, hi = max(f[0] for f in faces), min(f[1] for f in faces)
        if hi - lo > 1e-4:
            c = (lo + hi) / 2 * u + (n0 + (i + 0.5) * t) * n
            parts.append(_box(c[0], c[1], (hi - lo) / 2, t / 2, along))
    for a, e in zip(v, edges):
        length = float(np.hypot(*e))
        d = e / length
        if abs(d @ n) < 1e-6:  # parallel to the slabs: already exact
            continue
        m = np.array([-d[1], d[0]])
        lo, hi = _chord(v, a + (t - 1e-9) * m, d)
        lo, hi = max(lo, 0.0), min(hi, length)
        if hi - lo > 1e-4:
            c = a + (lo + hi) / 2 * d + t / 2 * m
            parts.append(_box(c[0], c[1], (hi - lo) / 2, t / 2, math.atan2(d[1], d[0])))
    for i in range(len(v)):
        e_in, e_out = -edges[i - 1], edges[i]
        e_in, e_out = e_in / np.hypot(*e_in), e_out / np.hypot(*e_out)
        angle = math.acos(float(np.clip(e_in @ e_out, -1.0, 1.0)))
        if angle >= math.pi / 2 - 1e-6:
            continue
        b = (e_in + e_out) / np.hypot(*(e_in + e_out))
        r0, r1 = TIP_LOSS, 1.2 * t / math.sin(angle / 2)
        half = r0 * math.tan(angle / 2)
        c = v[i] + (r0 + r1) / 2 * b
        parts.append(_box(c[0], c[1], (r1 - r0) / 2, half, math.atan2(b[1], b[0])))
    return parts


def path(points, width: float) -> list[Box]:
    """A stroke ``width`` wide along the polyline ``points`` (m), with mitred joins and
    square ends: one box per segment, lengthened at each join to meet its neighbour."""
    p = np.asarray(points, dtype=float)
    seg = np.diff(p, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    d = seg / lengths[:, None]
    ext = np.zeros((len(seg), 2))  # extension at the start, at the end
    for i in range(1, len(seg)):
        turn = math.acos(float(np.clip(d[i - 1] @ d[i], -1.0, 1.0)))
        e = width / 2 * math.tan(turn / 2)
        ext[i - 1, 1] = ext[i, 0] = e
    parts = []
    for i in range(len(seg)):
        s0, s1 = -ext[i, 0], lengths[i] + ext[i, 1]
        c = p[i] + (s0 + s1) / 2 * d[i]
        parts.append(_box(c[0], c[1], (s1 - s0) / 2, width / 2, math.atan2(d[i, 1], d[i, 0])))
    return parts


def _arc(cx: float, cy: float, rx: float, ry: float, degrees) -> list[tuple[float, float]]:
    return [(cx + rx * math.cos(math.radians(a)), cy + ry * math.sin(math.radians(a))) for a in degrees]


# ------------------------------------------------------------------ the 20 shapes (cm below)
def _scaled(points) -> list[tuple[float, float]]:
    return [(x * CM, y * CM) for x, y in points]


def _letter_r() -> list[Box]:  # 4.05 x 5.67
    w, h = STROKE / CM, 5.67
    y_top, y_mid = h - w / 2, 3.0                 # centre lines of the bowl's top and bottom bars
    rho, cy = (y_top - y_mid) / 2, (y_top + y_mid) / 2
    cx = 3.8 - rho - w / 2                        # the bowl reaches x = 3.8
    bowl = [(w / 2, y_top)] + _arc(cx, cy, rho, rho, range(90, -91, -30)) + [(w / 2, y_mid)]
    return (_rects((0, w * CM, 0, h * CM)) + path(_scaled(bowl), STROKE)
            + convex(_scaled([(2.7, 0), (4.05, 0), (2.85, y_mid), (1.5, y_mid)])))


def _letter_a() -> list[Box]:  # 4.99 x 5.70
    wd, h, s, top = 4.99, 5.70, 1.25, 1.4        # s: stroke width along x; top: width of the apex
    left = [(0, 0), (s, 0), (wd / 2 - top / 2 + s, h), (wd / 2 - top / 2, h)]
    right = [(wd - x, y) for x, y in left]
    return convex(_scaled(left)) + convex(_scaled(right)) + _rects((1.0 * CM, (wd - 1.0) * CM, 1.2 * CM, 2.3 * CM))


def _letter_v() -> list[Box]:  # 4.70 x 5.67
    wd, h, s, foot = 4.70, 5.67, 1.25, 1.3       # foot: width of the bottom
    left = [(wd / 2 - foot / 2, 0), (wd / 2 - foot / 2 + s, 0), (s, h), (0, h)]
    right = [(wd - x, y) for x, y in left]
    return convex(_scaled(left)) + convex(_scaled(right))


def _letter_g() -> list[Box]:  # 4.54 x 5.82
    w = STROKE / CM
    rx, ry = (4.54 - w) / 2 - 0.05, (5.82 - w) / 2 - 0.02  # less what the mitred joins add
    points = _arc(0, 0, rx, ry, np.arange(45, 360.1, 22.5)) + [(0.1, 0)]
    return path(_scaled(points), STROKE)


def _letter_e() -> list[Box]:  # 3.20 x 5.67
    w, wd, h = STROKE, 0.032, 0.0567
    return _rects((0, w, 0, h), (w, wd, h - w, h), (w, wd - 0.003, h / 2 - w / 2, h / 2 + w / 2), (w, wd, 0, w))


def _letter_m() -> list[Box]:  # 5.40 x 5.67
    wd, h, w, s, y_v = 5.40, 5.67, 1.1, 1.3, 1.2  # stems w, diagonals s along x, meeting at y_v
    left = [(wd / 2 - s / 2, y_v), (wd / 2 + s / 2, y_v), (s, h), (0, h)]
    right = [(wd - x, y) for x, y in left]
    return (_rects((0, w * CM, 0, h * CM), ((wd - w) * CM, wd * CM, 0, h * CM))
            + convex(_scaled(left)) + convex(_scaled(right)))


def _star() -> list[Box]:  # 5.75 x 6.05, one tip along -x
    """Ravens' star, tip radius 3.18 cm and inner radius 1.59 cm about its centre (Ravens'
    3.43 / 1.36 cm are measured from its bounding-box centre), in 16 boxes: per tip a
    thin box along its axis and one box flush with each side, and a square at the centre.
    The axis box reaches the tip; the sides meet a little beyond it (0.8 of the box's
    shortfall), so the tips lose under a millimetre and the sides stand out as little."""
    tip, inner, half_width, depth, past = 0.0318, 0.0159, 0.0012, 0.007, 0.01
    a_in = math.pi / 5
    half_angle = math.atan(inner * math.sin(a_in) / (tip - inner * math.cos(a_in)))
    reach = tip + 0.8 * half_width / math.tan(half_angle)  # where the sides meet
    half_angle = math.atan(inner * math.sin(a_in) / (reach - inner * math.cos(a_in)))
    parts = [_box(0.0, 0.0, 0.007, 0.007)]
    for k in range(5):
        a = math.pi + TWO_PI * k / 5
        u, n = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
        r1 = reach - half_width / math.tan(half_angle)
        parts.append(_box(*(r1 / 2 * u), r1 / 2, half_width, a))
        point = reach * u
        for s in (-1, 1):
            e = inner * (math.cos(a_in) * u + s * math.sin(a_in) * n) - point
            length = float(np.hypot(*e))
            d = e / length
            m = np.array([-d[1], d[0]]) * (1 if np.array([-d[1], d[0]]) @ -point > 0 else -1)  # inward
            s0, s1 = depth / math.tan(2 * half_angle), length + past
            c = point + (s0 + s1) / 2 * d + depth / 2 * m
            parts.append(_box(c[0], c[1], (s1 - s0) / 2, depth / 2, math.atan2(d[1], d[0])))
    return parts


def _heart() -> list[Box]:  # 5.75 x 5.27, point at -y
    s = 3.375                              # side of the square turned 45 degrees
    q = s / math.sqrt(8)
    return ([_box(0, 2 * q * CM, s / 2 * CM, s / 2 * CM, math.pi / 4)]
            + disc(s / 2 * CM, (-q * CM, 3 * q * CM), n=12) + disc(s / 2 * CM, (q * CM, 3 * q * CM), n=12))


def _lobes() -> list[Box]:  # 6 x 6: four discs of r 1.5 cm, radius 3.0 at the lobes, 2.12 between
    """Four circumscribed octagons (4 bands each) about (+-1.5, 0) and (0, +-1.5) cm; the
    two bands along each axis merge into one, so 14 boxes."""
    r = 0.015 / math.cos(math.pi / 8)
    inradius, half_side = 0.015, r * math.sin(math.pi / 8)
    parts = [_box(0.0, 0.0, 2 * inradius, half_side), _box(0.0, 0.0, half_side, 2 * inradius)]
    for cx, cy in ((0.015, 0.0), (-0.015, 0.0), (0.0, 0.015), (0.0, -0.015)):
        for k in (1, 3, 2 if cy == 0.0 else 0):  # not the band along the lobe's own axis (merged)
            parts.append(_box(cx, cy, inradius, half_side, k * math.pi / 4))
    return parts

B = BAR
SHAPES: list[tuple[str, list, float]] = [
    # ------------------------------------------------------------ train (0-13)
    ("letter-r", centred(_letter_r()), TWO_PI),                                            # 00
    ("letter-a", centred(_letter_a()), TWO_PI),                                            # 01
    ("triangle", centred(convex([(-0.03, 0.03), (0.03, 0.03), (0.0, -0.03)], along=0.0)), TWO_PI / 3),  # 02
    ("square", rects((0, 0.06, 0, 0.06)), math.pi / 2),                                    # 03
    ("plus", rects((0, 0.06, 0.015, 0.045), (0.015, 0.045, 0, 0.06)), math.pi / 2),        # 04
    ("letter-t", rects((0, 0.06, 0.06 - B, 0.06), (0.03 - B / 2, 0.03 + B / 2, 0, 0.06 - B)), TWO_PI),  # 05
    ("rhombus", centred(convex([(-0.0375, 0), (0, -0.03), (0.0375, 0), (0, 0.03)], along=0.0)), math.pi),  # 06
    ("pentagon", polygon(5, 0.03, phase=-math.pi / 2), TWO_PI / 5),                        # 07
    ("rectangle", rects((0, 0.075, 0, 0.045)), math.pi),                                   # 08
    ("four-lobes", _lobes(), math.pi / 2),                                                 # 09
    ("star", centred(_star()), TWO_PI / 5),                                                # 10
    ("circle", disc(0.03), 0.0),                                                           # 11
    ("letter-g", centred(_letter_g()), TWO_PI),                                            # 12
    ("letter-v", centred(_letter_v()), TWO_PI),                                            # 13
    # ------------------------------------------------------------- test (14-19)
    ("letter-e", centred(_letter_e()), TWO_PI),                                            # 14
    ("letter-l", rects((0, B, 0, 0.06), (B, 0.06, 0, B)), TWO_PI),                          # 15
    ("ring", ring(0.03, 0.0127, segments=16), 0.0),                                        # 16
    ("hexagon", polygon(6, 0.03), TWO_PI / 6),                                             # 17
    ("heart", centred(_heart()), TWO_PI),                                                  # 18
    ("letter-m", centred(_letter_m()), TWO_PI),                                            # 19
]
del B

#: Shape indices of each split.
SPLITS = {"train": tuple(range(14)), "test": tuple(range(14, 20))}


def shape(index: int) -> tuple[str, list, float]:
    """(name, parts, symmetry) of shape ``index`` (0-19)."""
    return SHAPES[index]


def bounds(parts) -> tuple[float, float, float, float]:
    """Axis-aligned bounding box ``(x_min, x_max, y_min, y_max)`` of the parts at yaw 0 (m)."""
    pts = np.concatenate([part_corners(p) for p in parts])
    return float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max())


def extent(parts) -> tuple[float, float]:
    """The x and y extent of the parts at yaw 0 (m), as Ravens' OBJ bounding boxes."""
    x0, x1, y0, y1 = bounds(parts)
    return x1 - x0, y1 - y0


def outline_radius(parts) -> float:
    """Exact distance from the origin to the farthest point of the parts' outline (m)."""
    r = 0.0
    for p in parts:
        x, y, _ = p.offset
        if isinstance(p, Cylinder):
            r = max(r, math.hypot(x, y) + p.radius)
            continue
        c, s = math.cos(p.yaw), math.sin(p.yaw)
        for a in (-1, 1):
            for b in (-1, 1):
                hx, hy = a * p.half_extents[0], b * p.half_extents[1]
                r = max(r, math.hypot(x + c * hx - s * hy, y + s * hx + c * hy))
    return r


def silhouette_parts(parts, thickness: float = 0.001) -> list:
    """The outline of ``parts`` as a flat layer ``thickness`` thick centred at z = 0."""
    out = []
    for p in parts:
        x, y, _ = p.offset
        if isinstance(p, Box):
            out.append(Box((p.half_extents[0], p.half_extents[1], thickness / 2), (x, y, 0.0), p.yaw))
        else:
            out.append(Cylinder(p.radius, thickness, (x, y, 0.0), p.yaw))
    return out
