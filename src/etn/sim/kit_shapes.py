"""The 20 procedural shapes of assembling-kits: flat extruded outlines made of boxes and cylinders.

Each shape is a list of :class:`~etn.sim.objects.Box` parts of height :data:`HEIGHT`
(no cylinders: PyBullet draws their caps unevenly shaded), centred at z = 0 and, in
xy, on the body's centre of mass as :func:`~etn.sim.objects.make_body` computes it
(the volume-weighted mean of the part offsets), so a body built at a pose reports
exactly that pose. Every shape fits in a circle of radius :data:`MAX_RADIUS` about
that centre, so five of them fit the kit board 9 cm apart at any rotation.

:data:`SHAPES` lists ``(name, parts, symmetry)``: the symmetry is the yaw period of the
outline (2 pi: none; 0: round, the rotation is ignored). Shapes 0-13 are the training
shapes, 14-19 the test shapes (Ravens' split of its 20 kit objects).
"""

from __future__ import annotations

import math

import numpy as np

from etn.sim.objects import Box, Cylinder

#: Extrusion height of every shape (m).
HEIGHT = 0.02
#: Every shape lies within this radius of its centre (m).
MAX_RADIUS = 0.043
#: Stroke width of letters and bars (m).
STROKE = 0.018
TWO_PI = 2 * math.pi


def _moved(part, dx: float, dy: float):
    x, y, z = part.offset
    if isinstance(part, Box):
        return Box(part.half_extents, (x + dx, y + dy, z), part.yaw)
    return Cylinder(part.radius, part.height, (x + dx, y + dy, z), part.yaw)


def centred(parts) -> list:
    """``parts`` shifted so that make_body's centre of mass lies at the origin."""
    volumes = np.array([p.volume for p in parts])
    com = (np.array([p.offset for p in parts]) * volumes[:, None]).sum(0) / volumes.sum()
    return [_moved(p, -com[0], -com[1]) for p in parts]


def rects(*boxes) -> list[Box]:
    """Boxes from rectangles ``(x0, x1, y0, y1)`` (m), then centred."""
    return centred([Box(((x1 - x0) / 2, (y1 - y0) / 2, HEIGHT / 2), ((x0 + x1) / 2, (y0 + y1) / 2, 0.0))
                    for x0, x1, y0, y1 in boxes])


def bar(length: float, width: float, angle: float, start: float = 0.0) -> Box:
    """A bar from ``start`` to ``start + length`` along direction ``angle`` from the origin."""
    mid = start + length / 2
    return Box((length / 2, width / 2, HEIGHT / 2), (mid * math.cos(angle), mid * math.sin(angle), 0.0), angle)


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


def ring(outer: float, inner: float, segments: int = 12) -> list[Box]:
    """A flat ring: ``segments`` radial boxes between inradii ``inner`` and ``outer``."""
    half_width = outer * math.tan(math.pi / segments)
    mid, half_len = (outer + inner) / 2, (outer - inner) / 2
    return [Box((half_len, half_width, HEIGHT / 2), (mid * math.cos(a), mid * math.sin(a), 0.0), a)
            for a in (2 * math.pi * k / segments for k in range(segments))]


W = STROKE
SHAPES: list[tuple[str, list, float]] = [
    # ------------------------------------------------------------ train (0-13)
    ("square", rects((0, 0.05, 0, 0.05)), math.pi / 2),
    ("rectangle", rects((0, 0.072, 0, 0.034)), math.pi),
    ("disc", polygon(16, 0.03), 0.0),  # 16 sides: boxes shade evenly, unlike a PyBullet cylinder
    ("plus", centred([bar(0.066, 0.02, 0.0, -0.033), bar(0.066, 0.02, math.pi / 2, -0.033)]), math.pi / 2),
    ("ell", rects((0, W, 0, 0.062), (W, 0.044, 0, W)), TWO_PI),
    ("tee", rects((0, 0.062, 0.056 - W, 0.056), (0.031 - W / 2, 0.031 + W / 2, 0, 0.056 - W)), TWO_PI),
    ("hexagon", polygon(6, 0.032), math.pi / 3),
    ("pentagon", polygon(5, 0.034), TWO_PI / 5),
    ("ring", ring(0.032, 0.013), 0.0),
    ("tri-blade", centred([bar(0.037, 0.02, a, 0.0) for a in (0.0, TWO_PI / 3, 2 * TWO_PI / 3)]), TWO_PI / 3),
    ("letter-h", rects((0, W, 0, 0.058), (0.054 - W, 0.054, 0, 0.058), (W, 0.054 - W, 0.02, 0.038)), math.pi),
    ("zigzag", rects((0, 0.042, 0.021, 0.042), (0.021, 0.063, 0, 0.021)), math.pi),
    ("letter-u", rects((0, W, 0, 0.056), (0.052 - W, 0.052, 0, 0.056), (W, 0.052 - W, 0, W)), TWO_PI),
    ("letter-e", rects((0, 0.016, 0, 0.066), (0.016, 0.046, 0, 0.016), (0.016, 0.04, 0.025, 0.041),
                       (0.016, 0.046, 0.05, 0.066)), TWO_PI),
    # ------------------------------------------------------------- test (14-19)
    ("octagon", polygon(8, 0.032, phase=math.pi / 8), math.pi / 4),
    ("star", centred(polygon(5, 0.016) + [bar(0.022, 0.014, a, 0.014) for a in
                                          (TWO_PI * k / 5 + math.pi / 5 for k in range(5))]), TWO_PI / 5),
    ("letter-f", rects((0, 0.017, 0, 0.064), (0.017, 0.046, 0.047, 0.064), (0.017, 0.04, 0.021, 0.038)), TWO_PI),
    ("capsule", [Box((0.022, 0.016, HEIGHT / 2))] + [_moved(p, s * 0.022, 0.0) for s in (-1, 1)
                                                     for p in polygon(12, 0.0165)], math.pi),
    ("arrow", centred([bar(0.062, 0.016, 0.0, -0.03)]
                      + [_moved(bar(0.03, 0.015, math.pi + s * 0.75), 0.03, 0.0) for s in (-1, 1)]), TWO_PI),
    ("pinwheel", [Box((0.0175, 0.009, HEIGHT / 2), (0.0175 * math.cos(a) - 0.009 * math.sin(a),
                                                   0.0175 * math.sin(a) + 0.009 * math.cos(a), 0.0), a)
                  for a in (math.pi / 2 * k for k in range(4))], math.pi / 2),
]
del W

#: Shape indices of each split.
SPLITS = {"train": tuple(range(14)), "test": tuple(range(14, 20))}


def shape(index: int) -> tuple[str, list, float]:
    """(name, parts, symmetry) of shape ``index`` (0-19)."""
    return SHAPES[index]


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
