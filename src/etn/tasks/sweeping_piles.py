"""sweeping-piles: push a pile of 50 small cubes into a 12 x 12 cm zone with a spatula.

Scene (as Ravens' ``ravens/tasks/sweeping_piles.py``): 50 cubes of 1 cm and
1 g, scattered with random yaws over x in [0.4, 0.6], y in [-0.1, 0.1] (drawn apart from
each other, so the pile starts at rest), and a flat, visual-only 12 x 12 cm goal zone
with a random pose elsewhere on the table. The effector is the spatula
(``etn.sim.spatula``) and the action a push (``etn.sim.push``: start and end of the
push; the blade faces the push direction, the thetas are ignored).

Zone metric: one point per cube (a 1 cm cube gives a single grid point), so the score
is the share of cube centres inside the zone; the episode is done when all 50 are in.

Physics cost: 50 cubes are most of a step's cost, so they are simulated cheaply: box
collision shapes, maximal coordinates, sleeping enabled, and they start asleep (they
lie exactly at rest). A sleeping cube costs next to nothing and wakes when something
comes near; since PyBullet joins bodies whose bounding boxes (grown by its contact
threshold, ``etn.sim.world.CONTACT_THRESHOLD``) overlap into one island, a pile or a
heap wakes as a whole. After every action (``after_step``), once the scene has
settled, the cubes at rest are put back to sleep, so the tool's flight to the next push
is cheap. (The spatula also declares fewer solver iterations for its world, see
``etn.sim.spatula``.)

Oracle (ours, not Ravens'): every push runs from behind a cube outside the zone towards
a point of the zone near its centre and sweeps a band as wide as the blade. The blade
sets down behind every cube of its band (it never lands on a cube) and stops as soon as
its face is ``ENTRY_MARGIN`` inside the zone (or, for a push that would not enter it
squarely, once the heap it gathers is centred on the aim point), so the cubes end just
inside and the cubes already in the zone are disturbed as little as possible. The
candidate that brings the most cubes from outside into the zone wins; among equals the
one whose first cube is farthest from the zone, as in Ravens' oracle. It draws nothing
from its generator: the scene decides.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet

from etn.sim import shapes
from etn.sim.objects import Box, make_body
from etn.sim.push import END_BACK, START_BACK, push
from etn.sim.spatula import Spatula
from etn.tasks.base import Goal, Task, inverse

N_CUBES = 50
#: Cube edge (m) and mass (kg), and the lateral friction of the cubes.
CUBE_SIZE, CUBE_MASS, CUBE_FRICTION = 0.01, 0.001, 0.5
#: The cubes' centres are drawn in this box (m), at least CUBE_GAP apart (more than a
#: cube's diagonal, so no two overlap whatever their yaws).
PILE_X, PILE_Y = (0.4, 0.6), (-0.1, 0.1)
CUBE_GAP = 0.0145
ZONE_SIZE = (0.12, 0.12)
#: Width and thickness (m) of the drawn zone outline (inside the zone's edge): Ravens'
#: ``zone/zone.urdf`` (a 6 mm band, 1 mm thick).
ZONE_LINE, ZONE_THICKNESS = 0.006, 0.001
#: Ravens' colours: the cubes keep ``block/small.urdf``'s red; the zone is pure green.
CUBE_COLOR, ZONE_COLOR = "red", shapes.MARK_GREEN
#: After an action, cubes slower than this (m/s, rad/s) are put to sleep.
SLEEP_SPEED, SLEEP_SPIN = 0.005, 0.5

#: Oracle: half the blade width, and the band (m) whose cubes a push gathers.
_HALF_BLADE = Spatula.WIDTH / 2
GATHER = _HALF_BLADE - 0.002
#: Cubes within this distance (m) of the push line must not be under the blade as it
#: sets down (half the blade plus a cube's half diagonal plus a margin).
CLEAR = _HALF_BLADE + CUBE_SIZE / math.sqrt(2) + 0.003
#: The blade sets down this far (m) behind the last cube of its band: half its thickness,
#: a cube's half diagonal and a margin.
SET_DOWN = Spatula.THICKNESS / 2 + CUBE_SIZE / math.sqrt(2) + 0.004
#: Depth (m) a gathered cube adds to the heap in front of the blade (loose packing).
HEAP_PER_CUBE = CUBE_SIZE**2 / (0.6 * Spatula.WIDTH)
#: A push stops once the blade's face is this far (m) inside the zone (None: at the aim).
ENTRY_MARGIN = 0.012
#: Aim points beside the zone centre, across the push direction (m).
AIM_OFFSETS = (0.0, -0.02, 0.02)


def zone_outline_parts(size=ZONE_SIZE, line: float = ZONE_LINE, thickness: float = ZONE_THICKNESS) -> list[Box]:
    """Four thin bars along the inside of a size[0] x size[1] rectangle centred at the origin."""
    hx, hy, w, z = size[0] / 2, size[1] / 2, line / 2, thickness / 2
    return [Box((w, hy, z), (hx - w, 0.0, z)), Box((w, hy, z), (-hx + w, 0.0, z)),
            Box((hx - line, w, z), (0.0, hy - w, z)), Box((hx - line, w, z), (0.0, -hy + w, z))]


def make_cube(world, x: float, y: float, yaw: float, collision_shape: int, visual_shape: int) -> int:
    """One cube resting on the table, asleep until touched (see the module docstring)."""
    p = world.p
    body = p.createMultiBody(CUBE_MASS, collision_shape, visual_shape, basePosition=[x, y, CUBE_SIZE / 2],
                             baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]), useMaximalCoordinates=True)
    p.changeDynamics(body, -1, lateralFriction=CUBE_FRICTION, spinningFriction=0.001,
                     activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING)
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_SLEEP)
    return world.add_body(body, "rigid", extent=(CUBE_SIZE,) * 3)


class SweepingPiles(Task):
    name = "sweeping-piles"
    #: ground-truth state (etn.state): the cubes; the zone
    state_slots = (("objects", N_CUBES), ("fixtures", 1))
    max_steps = 20
    effector = "spatula"
    primitive = staticmethod(push)

    def reset(self, world, rng):
        super().reset(world, rng)
        lo = np.array([PILE_X[0], PILE_Y[0]])
        hi = np.array([PILE_X[1], PILE_Y[1]])
        pile = ((lo + hi) / 2).tolist() + [0.0]
        self.reserve(pile, tuple(hi - lo + CUBE_SIZE))  # the zone goes elsewhere
        zone = self.scene_pose(rng, ZONE_SIZE, "zone")
        make_body(world, zone_outline_parts(), (zone[0], zone[1], 0.0), yaw=zone[2],
                  color=shapes.rgba(ZONE_COLOR), collision=False)
        xy = []
        while len(xy) < N_CUBES:  # random sequential placement, at least CUBE_GAP apart
            c = rng.uniform(lo, hi)
            if all((c[0] - q[0]) ** 2 + (c[1] - q[1]) ** 2 >= CUBE_GAP**2 for q in xy):
                xy.append(c)
        p = world.p
        half = [CUBE_SIZE / 2] * 3
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(shapes.rgba(CUBE_COLOR)),
                                  specularColor=[0, 0, 0])
        cubes = [make_cube(world, c[0], c[1], rng.uniform(0.0, 2.0 * math.pi), col, vis) for c in xy]
        for cube in cubes:
            self.sizes[cube] = (CUBE_SIZE,) * 3
        self.goals.append(Goal(cubes, [0.0] * N_CUBES, np.ones((N_CUBES, 1)), [zone], metric="zone",
                               replace=True, rotations=False, zone_pose=np.asarray(zone), zone_size=ZONE_SIZE))

    def goal_score(self, world, goal) -> float:
        """The zone metric of the base class for 1 cm cubes (one point each, at the centre),
        computed from the cube centres at once."""
        if goal.metric != "zone" or any(self.sizes.get(b) != (CUBE_SIZE,) * 3 for b in goal.objects):
            return super().goal_score(world, goal)
        cid = world.p._client
        pos = np.array([pybullet.getBasePositionAndOrientation(b, physicsClientId=cid)[0] for b in goal.objects])
        inside = in_zone(pos[:, :2], goal.zone_pose, goal.zone_size) & (pos[:, 2] < 0.3)
        return goal.max_reward * float(inside.mean())

    def after_step(self, world) -> bool:
        """Put the cubes at rest back to sleep (velocity zeroed), so that the next push pays
        only for the cubes it touches; returns False (nothing moved)."""
        p, cid = world.p, world.p._client
        for cube in self.goals[0].objects if self.goals else ():
            v, w = pybullet.getBaseVelocity(cube, physicsClientId=cid)
            if np.dot(v, v) < SLEEP_SPEED**2 and np.dot(w, w) < SLEEP_SPIN**2:
                pybullet.resetBaseVelocity(cube, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
                p.changeDynamics(cube, -1, activationState=p.ACTIVATION_STATE_SLEEP)
        return False

    # ---------------------------------------------------------------- oracle
    def oracle(self, world, rng):
        """The push that gathers the most cubes from outside the zone (module docstring)."""
        if not self.goals:
            return None
        goal = self.goals[0]
        xy = np.array([world.pose(b)[0][:2] for b in goal.objects])
        return plan_push(xy, goal.zone_pose, goal.zone_size)


def in_zone(xy, zone, size=ZONE_SIZE, margin: float = 0.0) -> np.ndarray:
    """Which points (N, 2) lie inside the zone (x, y, yaw) of ``size``, ``margin`` inside its edge."""
    local = _to_zone(xy, zone)
    return (np.abs(local[:, 0]) < size[0] / 2 - margin) & (np.abs(local[:, 1]) < size[1] / 2 - margin)


def _to_zone(xy, zone) -> np.ndarray:
    inv = inverse(zone)
    c, s = math.cos(inv[2]), math.sin(inv[2])
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return np.stack([inv[0] + c * xy[:, 0] - s * xy[:, 1], inv[1] + s * xy[:, 0] + c * xy[:, 1]], axis=1)


def _face_entry(origin, u, n, zone, size, margin: float) -> np.ndarray:
    """For each push (rows of ``origin``, ``u``, ``n``: (C, 2)), the smallest s for which the
    blade's face (the segment of half-width ``_HALF_BLADE`` across ``n`` at ``origin + s u``)
    lies inside the zone shrunk by ``margin``; NaN where it never does."""
    yaw = -float(zone[2])
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.stack([c * u[:, 0] - s * u[:, 1], s * u[:, 0] + c * u[:, 1]], axis=1)  # u in the zone frame
    half = np.array([size[0] / 2 - margin, size[1] / 2 - margin])
    enter = np.full(len(origin), -np.inf)
    leave = np.full(len(origin), np.inf)
    ok = np.ones(len(origin), dtype=bool)
    for sign in (-1.0, 1.0):
        q = _to_zone(origin + sign * _HALF_BLADE * n, zone)
        for k in range(2):
            flat = np.abs(d[:, k]) < 1e-12
            ok &= ~flat | (np.abs(q[:, k]) < half[k])
            dk = np.where(flat, 1.0, d[:, k])
            t0, t1 = (-half[k] - q[:, k]) / dk, (half[k] - q[:, k]) / dk
            enter = np.where(flat, enter, np.maximum(enter, np.minimum(t0, t1)))
            leave = np.where(flat, leave, np.minimum(leave, np.maximum(t0, t1)))
    return np.where(ok & (enter <= leave), enter, np.nan)


def plan_push(xy, zone, size=ZONE_SIZE):
    """The oracle's push ``{"pick": start, "place": end}`` for cubes at ``xy`` (N, 2), or None
    if every cube is in the zone (see the module docstring)."""
    from etn import geometry

    xy = np.asarray(xy, dtype=np.float64)
    outside = ~in_zone(xy, zone, size)
    if not outside.any():
        return None
    centre = np.asarray(zone[:2], dtype=np.float64)
    lo, hi = geometry.BOUNDS[:2, 0], geometry.BOUNDS[:2, 1]
    # Candidates: every cube outside the zone, towards each aim point.
    anchors = xy[outside]
    to_centre = centre - anchors
    dist = np.linalg.norm(to_centre, axis=1)
    across = np.stack([-to_centre[:, 1], to_centre[:, 0]], axis=1) / dist[:, None]
    offsets = np.repeat(np.asarray(AIM_OFFSETS, dtype=np.float64), len(anchors))
    origin = np.tile(anchors, (len(AIM_OFFSETS), 1))
    dist = np.tile(dist, len(AIM_OFFSETS))
    aim = centre + offsets[:, None] * np.tile(across, (len(AIM_OFFSETS), 1))
    u = aim - origin
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    n = np.stack([-u[:, 1], u[:, 0]], axis=1)
    rel = xy[None, :, :] - origin[:, None, :]
    along = np.einsum("cnk,ck->cn", rel, u)
    side = np.abs(np.einsum("cnk,ck->cn", rel, n))
    # Set down behind every cube of the band that would be under the blade.
    first = np.zeros(len(origin))
    for _ in range(len(xy)):
        behind = (side < CLEAR) & (along < first[:, None]) & (along > first[:, None] - CUBE_GAP - 0.02)
        more = behind.any(axis=1)
        if not more.any():
            break
        first = np.where(more, np.where(behind, along, np.inf).min(axis=1), first)
    aim_along = np.einsum("ck,ck->c", aim - origin, u)
    band = (side < GATHER) & (along >= first[:, None] - 1e-9)
    heap = HEAP_PER_CUBE * (band & (along <= aim_along[:, None])).sum(axis=1)
    stop = aim_along - Spatula.THICKNESS / 2 - np.maximum(CUBE_SIZE / 2, heap / 2)
    if ENTRY_MARGIN is not None:  # stop once the blade's face is just inside the zone
        entry = _face_entry(origin, u, n, zone, size, ENTRY_MARGIN)
        stop = np.where(np.isnan(entry), stop, np.minimum(stop, entry - Spatula.THICKNESS / 2))
    reached = along <= (stop + Spatula.THICKNESS / 2 + CUBE_SIZE / 2)[:, None]
    count = (band & reached & outside[None, :]).sum(axis=1)
    pick = origin + (first - SET_DOWN + START_BACK)[:, None] * u
    place = origin + (stop + END_BACK)[:, None] * u
    valid = np.all((pick >= lo) & (pick <= hi) & (place >= lo) & (place <= hi), axis=1)
    if valid.any():  # most cubes gathered, then the farthest first cube, then the centre aim
        order = np.lexsort((-np.arange(len(origin)), -np.abs(offsets), dist, count, valid))
        best = int(order[-1])
        start, end = pick[best], place[best]
    else:  # nothing fits the workspace: push the farthest cube towards the centre, clipped
        i = int(np.argmax(dist))
        start = np.clip(origin[i] - (SET_DOWN - START_BACK) * u[i], lo, hi)
        end = centre + (END_BACK - 0.01) * u[i]
    # The thetas are ignored by the push; 0, as Ravens' oracle gives for sweeping.
    return {"pick": np.array([start[0], start[1], 0.0], dtype=np.float32),
            "place": np.array([end[0], end[1], 0.0], dtype=np.float32)}
