"""Procedural bodies built from boxes and cylinders (no asset files).

A body is a list of *parts* in the body frame, fused into one PyBullet link
with ``createCollisionShapeArray`` / ``createVisualShapeArray``. The body frame
sits at ``position`` with yaw ``yaw`` (CCW about +z, radians); part offsets and
yaws are in that frame, metres / radians.

Example: a 4 cm red block resting on the table at (0.5, 0.1)::

    block = box(world, (0.02, 0.02, 0.02), (0.5, 0.1), color=(1, 0, 0, 1))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: PyBullet keeps at most this many shapes of a compound collision or visual shape
#: (it drops the rest without a word), so a body has at most this many parts.
MAX_PARTS = 16
#: Friction defaults: high enough that a placed 4 cm block stays put on the table
#: and on other blocks; spinning friction stops idle rotation.
LATERAL_FRICTION = 0.8
SPINNING_FRICTION = 0.001


@dataclass(frozen=True)
class Box:
    """A box part. ``half_extents`` (hx, hy, hz) in m, centred at ``offset``, turned by ``yaw``."""

    half_extents: tuple[float, float, float]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    @property
    def volume(self) -> float:
        return 8.0 * float(np.prod(self.half_extents))

    @property
    def bottom(self) -> float:
        """Lowest z of the part in the body frame."""
        return self.offset[2] - self.half_extents[2]


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder part of ``radius`` and total ``height`` (m), centred at ``offset``."""

    radius: float
    height: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    @property
    def volume(self) -> float:
        return float(np.pi * self.radius**2 * self.height)

    @property
    def bottom(self) -> float:
        return self.offset[2] - 0.5 * self.height


def extent(parts) -> tuple[float, float, float]:
    """Full extents (sx, sy, sz) in m of the bounding box, in the body frame, of ``parts``.

    A cylinder counts as its bounding square; a part turned by its ``yaw`` by its turned corners.
    """
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for part in parts:
        if isinstance(part, Cylinder):
            hx = hy = part.radius
            hz = 0.5 * part.height
        else:
            hx, hy, hz = part.half_extents
        c, s = np.cos(part.yaw), np.sin(part.yaw)
        corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]]) @ np.array([[c, s], [-s, c]])
        xyz = np.concatenate([corners, np.zeros((4, 1))], axis=1) + np.asarray(part.offset, dtype=np.float64)
        lo = np.minimum(lo, np.min(xyz, axis=0) - [0.0, 0.0, hz])
        hi = np.maximum(hi, np.max(xyz, axis=0) + [0.0, 0.0, hz])
    return tuple(float(v) for v in hi - lo)


def part_corners(part) -> np.ndarray:
    """(4, 2) xy corners of a part's footprint in the body frame (a Cylinder: its axis-aligned
    bounding square, whatever its yaw: a circle does not turn)."""
    if isinstance(part, Cylinder):
        hx = hy = part.radius
        c, s = 1.0, 0.0
    else:
        hx, hy = part.half_extents[0], part.half_extents[1]
        c, s = np.cos(part.yaw), np.sin(part.yaw)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(part.offset[:2])


def _shape_args(p, parts) -> dict:
    """Keyword arguments shared by createCollisionShapeArray and createVisualShapeArray."""
    args = dict(shapeTypes=[], halfExtents=[], radii=[], lengths=[],
                collisionFramePositions=[], collisionFrameOrientations=[])
    for part in parts:
        if isinstance(part, Box):
            args["shapeTypes"].append(p.GEOM_BOX)
            args["halfExtents"].append(list(part.half_extents))
            args["radii"].append(0.0)
            args["lengths"].append(0.0)
        elif isinstance(part, Cylinder):
            args["shapeTypes"].append(p.GEOM_CYLINDER)
            args["halfExtents"].append([0.0, 0.0, 0.0])
            args["radii"].append(part.radius)
            args["lengths"].append(part.height)
        else:
            raise TypeError(f"unknown part {part!r}")
        args["collisionFramePositions"].append(list(part.offset))
        args["collisionFrameOrientations"].append(p.getQuaternionFromEuler([0, 0, part.yaw]))
    return args


def make_body(world, parts, position, yaw: float = 0.0, mass: float = 0.1,
              color=(0.5, 0.5, 0.5, 1.0), fixed: bool = False, collision: bool = True,
              kind: str | None = None, friction: float = LATERAL_FRICTION, visual_parts=None) -> int:
    """Create one body from ``parts`` and register it with ``world``; returns its body id.

    Args:
        world: the :class:`etn.sim.world.World`.
        parts: list of :class:`Box` / :class:`Cylinder` in the body frame, at most
            :data:`MAX_PARTS`.
        position: (x, y, z) of the body frame in world metres, or (x, y) to
            rest the body's lowest part on the table (z = -lowest part bottom).
        yaw: body yaw about +z, radians.
        mass: kg; ignored (0, static) when ``fixed`` or without collision.
        color: rgba in 0..1, one colour for the whole body.
        fixed: a static body (mass 0) that does not move and cannot be picked.
        collision: False for a visual-only marker (e.g. a goal zone).
        kind: registry kind; default "fixed" for static bodies, else "rigid".
        friction: lateral friction of the body.
        visual_parts: parts drawn instead of ``parts`` (e.g. a finer outline than the
            collision shape needs); ``parts`` still give the collision and the mass.
    """
    p = world.p
    parts = list(parts)
    for name, group in (("parts", parts), ("visual_parts", visual_parts or ())):
        if len(group) > MAX_PARTS:
            raise ValueError(f"a body has at most {MAX_PARTS} {name} (PyBullet drops the rest), got {len(group)}")
    if len(position) == 2:
        position = (position[0], position[1], -min(part.bottom for part in parts))
    static = fixed or not collision
    args = _shape_args(p, parts)
    col = -1
    if collision:
        col = p.createCollisionShapeArray(**args)
    vargs = args if visual_parts is None else _shape_args(p, list(visual_parts))
    vis = p.createVisualShapeArray(
        shapeTypes=vargs["shapeTypes"], halfExtents=vargs["halfExtents"], radii=vargs["radii"],
        lengths=vargs["lengths"], visualFramePositions=vargs["collisionFramePositions"],
        visualFrameOrientations=vargs["collisionFrameOrientations"])
    # Centre of mass at the volume-weighted centroid of the parts, so that
    # asymmetric bodies (an L block) balance where they physically should.
    volumes = np.array([part.volume for part in parts])
    com = (np.array([part.offset for part in parts]) * volumes[:, None]).sum(0) / volumes.sum()
    body = p.createMultiBody(
        baseMass=0.0 if static else float(mass), baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis, basePosition=list(position),
        baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
        baseInertialFramePosition=com.tolist())
    p.changeVisualShape(body, -1, rgbaColor=list(color), specularColor=[0, 0, 0])
    if collision:
        p.changeDynamics(body, -1, lateralFriction=friction, spinningFriction=SPINNING_FRICTION)
    world.add_body(body, kind or ("fixed" if static else "rigid"), extent=extent(parts))
    return body


def box(world, half_extents, position, yaw: float = 0.0, **kwargs) -> int:
    """A single box of ``half_extents`` (m) centred at ``position``; see :func:`make_body`."""
    return make_body(world, [Box(tuple(half_extents))], position, yaw=yaw, **kwargs)


def cylinder(world, radius: float, height: float, position, yaw: float = 0.0, **kwargs) -> int:
    """A single vertical cylinder centred at ``position``; see :func:`make_body`."""
    return make_body(world, [Cylinder(radius, height)], position, yaw=yaw, **kwargs)
