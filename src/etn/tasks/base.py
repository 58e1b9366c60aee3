"""Task base: scene sampling, goals, pose/zone metrics with partial credit, and the oracle.

A task builds its scene in :meth:`Task.reset` from a seeded ``numpy.random.Generator``
(never the global RNG), then describes success as a list of :class:`Goal` steps that
are scored in order (Ravens' convention: google-research/ravens, ``ravens/tasks/task.py``):

* only ``goals[0]`` is scored; its score is ``max_reward`` times the share of its
  objects that sit on an allowed target;
* :meth:`Task.reward` returns the change of the episode total since the last call
  (negative when an object is knocked away); once a goal's score is within 0.01 of
  its ``max_reward`` the goal is popped and its reward is banked in ``progress``;
* :meth:`Task.done` is true when no goals remain or the total exceeds 0.99.

Poses here are planar, ``(x, y, yaw)`` in world metres / radians: both metrics
ignore z, and the suction primitive finds heights by contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from etn import geometry
from etn import state as gt_state
from etn.sim.objects import Box, Cylinder, part_corners
from etn.sim.primitives import pick_place

#: Ravens' default tolerances: 1 cm in xy, 15 degrees in yaw.
POS_EPS = 0.01
ROT_EPS = math.pi / 12
#: Zone metric: objects are sampled as a grid of points with this spacing (m).
ZONE_POINT_SPACING = 0.02


# ------------------------------------------------------------------ planar poses
def yaw_of(quat) -> float:
    """Yaw (rotation about +z, the Z of an XYZ Euler decomposition) of an xyzw quaternion."""
    x, y, z, w = (float(q) for q in quat)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def planar_pose(world, body_id: int) -> np.ndarray:
    """(x, y, yaw) of a body's reported (centre-of-mass) frame."""
    pos, quat = world.pose(body_id)
    return np.array([pos[0], pos[1], yaw_of(quat)])


def compose(a, b) -> np.ndarray:
    """SE(2) product ``a * b`` of (x, y, yaw) poses."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def inverse(a) -> np.ndarray:
    """SE(2) inverse of an (x, y, yaw) pose."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]])


def symmetric_yaw_error(yaw, target_yaw, symmetry: float) -> float:
    """Signed yaw change in [-symmetry/2, symmetry/2) taking ``yaw`` onto ``target_yaw``
    modulo ``symmetry``; 0 when ``symmetry`` is 0 (rotation ignored)."""
    if symmetry <= 0:
        return 0.0
    return (target_yaw - yaw + symmetry / 2) % symmetry - symmetry / 2


def is_match(pose, target, symmetry: float, pos_eps: float = POS_EPS, rot_eps: float = ROT_EPS) -> bool:
    """Ravens' pose match: xy within ``pos_eps`` and, unless ``symmetry`` is 0, the yaw
    error modulo ``symmetry`` below ``rot_eps``."""
    if math.hypot(pose[0] - target[0], pose[1] - target[1]) >= pos_eps:
        return False
    return abs(symmetric_yaw_error(pose[2], target[2], symmetry)) < rot_eps


# ------------------------------------------------------------------ goals
@dataclass
class Goal:
    """One scored step of a task.

    Attributes:
        objects: body ids to be placed.
        symmetries: per object, the yaw period of its shape (2 pi: no symmetry;
            0: rotation ignored).
        matches: (n_objects, n_targets) 0/1 matrix, which object may go to which target.
        targets: (n_targets, 3) target poses (x, y, yaw) of the objects' frames.
        metric: "pose" (objects on targets) or "zone" (share of object points in a zone).
        max_reward: what completing this goal is worth (the goals of a task sum to 1).
        replace: the oracle may send two objects to the same target.
        rotations: the oracle turns objects to the target yaw (else place theta 0).
        pos_eps, rot_eps: pose-metric tolerances (m, rad).
        zone_pose, zone_size: zone metric, the zone's (x, y, yaw) and (sx, sy) extent.
    """

    objects: list[int]
    symmetries: list[float]
    matches: np.ndarray
    targets: np.ndarray
    metric: str = "pose"
    max_reward: float = 1.0
    replace: bool = False
    rotations: bool = True
    pos_eps: float = POS_EPS
    rot_eps: float = ROT_EPS
    zone_pose: np.ndarray | None = None
    zone_size: tuple[float, float] | None = None

    def __post_init__(self):
        self.objects = [int(o) for o in self.objects]
        self.symmetries = [float(s) for s in self.symmetries]
        self.matches = np.asarray(self.matches, dtype=bool).reshape(len(self.objects), -1)
        self.targets = np.asarray(self.targets, dtype=np.float64).reshape(-1, 3)
        if self.metric not in ("pose", "zone"):
            raise ValueError(f"metric must be 'pose' or 'zone', got {self.metric!r}")
        if len(self.symmetries) != len(self.objects):
            raise ValueError("one symmetry per object")
        if self.metric == "pose" and self.matches.shape[1] != len(self.targets):
            raise ValueError(f"matches {self.matches.shape} does not fit {len(self.targets)} targets")


# ------------------------------------------------------------------ footprints
def footprint_radius(parts) -> float:
    """Distance from the body origin to the farthest point of its parts' footprint."""
    return float(max(np.linalg.norm(part_corners(p), axis=1).max() for p in parts))


def as_parts(footprint) -> list:
    """A list of parts, or (sx, sy[, sz]) full extents of a box centred at the origin."""
    if isinstance(footprint, (Box, Cylinder)):
        return [footprint]
    if all(isinstance(p, (Box, Cylinder)) for p in footprint):
        return list(footprint)
    return [Box((footprint[0] / 2, footprint[1] / 2, 0.0))]


# Cell-centre coordinates of the heightmap grid (rows along y, columns along x).
_CELL_Y, _CELL_X = np.meshgrid(
    geometry.BOUNDS[1, 0] + (np.arange(geometry.HEIGHTMAP_SHAPE[0]) + 0.5) * geometry.PIXEL_SIZE,
    geometry.BOUNDS[0, 0] + (np.arange(geometry.HEIGHTMAP_SHAPE[1]) + 0.5) * geometry.PIXEL_SIZE,
    indexing="ij")


# ------------------------------------------------------------------ task
class Task:
    """Base class of a benchmark task; subclasses say only what is special about them.

    A subclass sets ``name`` and ``max_steps`` and implements :meth:`reset`, which
    must call ``super().reset(world, rng)`` first, build its bodies (with
    :meth:`random_pose` for collision-free placement) and append its :class:`Goal` s.
    """

    name = "task"
    max_steps = 10
    effector = "suction"
    #: the motion primitive, ``(world, pick, place) -> (ok, reason)``: the suction pick-and-place
    primitive = staticmethod(pick_place)
    #: PyBullet solver iterations per step for this task's world (None: PyBullet's 50).
    solver_iterations: int | None = None
    #: "train" or "test": for tasks whose assets differ by split; only assembling-kits
    #: uses it (train shapes 0-13, test shapes 14-19), the others ignore it.
    mode = "train"
    #: goal-conditioned tasks show the desired arrangement as a goal image instead of marks
    #: in the scene: their ``reset`` fills ``goal_arrangement`` and the env renders it
    goal_conditioned = False
    #: The ground-truth state's layout (``etn.state``): (role, slots) pairs in order, the most
    #: bodies of each role any episode has (the roles of :meth:`state_bodies`); None: no layout.
    state_slots: tuple[tuple[str, int], ...] | None = None

    def __init__(self):
        self.goals: list[Goal] = []
        self.progress = 0.0
        self.total = 0.0
        self.sizes: dict[int, tuple[float, float, float]] = {}
        self._occupied = np.zeros(geometry.HEIGHTMAP_SHAPE, dtype=bool)
        self.rng: np.random.Generator | None = None
        #: goal-conditioned tasks: (body, planar pose (x, y, yaw) of its frame, height of its
        #: frame above the table or None for where it rests now) of the goal arrangement
        self.goal_arrangement: list[tuple[int, np.ndarray, float | None]] = []
        self._state_bodies: dict[str, list[int]] | None = None

    # ---------------------------------------------------------------- scene
    def reset(self, world, rng: np.random.Generator) -> None:
        """Clear the goals, the score and the occupancy map (subclasses build the scene)."""
        self.goals = []
        self.progress = 0.0
        self.total = 0.0
        self.sizes = {}
        self._occupied = np.zeros(geometry.HEIGHTMAP_SHAPE, dtype=bool)
        self.rng = rng  # the scene's generator, kept for what the task adds later (after_step)
        self.goal_arrangement = []
        self._state_bodies = None

    def after_step(self, world) -> bool:
        """Called by the environment after every action, once the scene has settled and
        the reward was taken: a task may change the scene here (palletizing-boxes spawns
        its next box), drawing from ``self.rng`` only. Returns True if it changed
        anything, so that the environment lets the scene settle again."""
        return False

    def random_pose(self, rng: np.random.Generator, footprint, reserve: bool = True):
        """A collision-free planar pose (x, y, yaw) for a body, or ``None`` if none fits.

        As Ravens' ``get_random_pose``: a cell is drawn uniformly among the free
        cells farther than the body's footprint radius from every occupied cell and
        from the workspace edge, and the yaw uniformly in [0, 2 pi). ``footprint`` is
        the body's parts (or its (sx, sy) extent); with ``reserve`` its footprint at
        the drawn pose is marked occupied for the next draws.
        """
        parts = as_parts(footprint)
        free = ~self._occupied
        free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
        clearance = ndimage.distance_transform_edt(free) * geometry.PIXEL_SIZE
        cells = np.argwhere(clearance > footprint_radius(parts) + geometry.PIXEL_SIZE)
        if len(cells) == 0:
            return None
        u, v = cells[rng.integers(len(cells))]
        x, y = geometry.pixel_to_world((u, v))
        pose = np.array([x, y, rng.uniform(0.0, 2.0 * math.pi)])
        if reserve:
            self.reserve(pose, parts)
        return pose

    def reserve(self, pose, footprint) -> None:
        """Mark the footprint of a body at planar ``pose`` as occupied."""
        x, y = _CELL_X, _CELL_Y
        # Cell centres in the body frame.
        c, s = math.cos(pose[2]), math.sin(pose[2])
        dx, dy = x - pose[0], y - pose[1]
        bx, by = c * dx + s * dy, -s * dx + c * dy
        for part in as_parts(footprint):
            px, py = bx - part.offset[0], by - part.offset[1]
            if isinstance(part, Cylinder):
                inside = px**2 + py**2 <= part.radius**2
            else:
                cp, sp = math.cos(part.yaw), math.sin(part.yaw)
                qx, qy = cp * px + sp * py, -sp * px + cp * py
                hx, hy = part.half_extents[0], part.half_extents[1]
                inside = (np.abs(qx) <= hx + geometry.PIXEL_SIZE) & (np.abs(qy) <= hy + geometry.PIXEL_SIZE)
            self._occupied |= inside

    def scene_pose(self, rng, footprint, what: str):
        """:meth:`random_pose` for an essential body: raises if the scene has no room."""
        pose = self.random_pose(rng, footprint)
        if pose is None:
            raise RuntimeError(f"{self.name}: no free space left for the {what}")
        return pose

    # ---------------------------------------------------------------- ground-truth state
    @classmethod
    def state_size(cls) -> int:
        """Slots S of the task's ground-truth state (0 without a ``state_slots`` layout)."""
        return sum(int(n) for _, n in cls.state_slots or ())

    def state_bodies(self, world) -> dict[str, list[int]]:
        """The bodies of each role of the ground-truth state, in slot order.

        By default: ``"objects"``, the goal objects in the order of the goals (each once);
        ``"fixtures"``, the fixed bodies (fixtures, targets and markers) in creation order;
        ``"others"``, the remaining movable bodies (distractors) in creation order. Called
        once per episode, on the first :meth:`state` after ``reset``; tasks may override it.
        """
        objects = list(dict.fromkeys(obj for goal in self.goals for obj in goal.objects))
        taken = set(objects)
        return {"objects": objects,
                "fixtures": [b for b in sorted(world.fixed_ids) if b not in taken],
                "others": [b for b in sorted(world.rigid_ids) if b not in taken]}

    def state(self, world) -> np.ndarray | None:
        """The ground-truth state (``etn.state``: (S, 8) float32, slots by ``state_slots``),
        or None for a task without a layout.

        Raises:
            RuntimeError: a role has more bodies than its slots, or bodies of a role the
                layout does not list (the task's ``state_slots`` is wrong).
        """
        if self.state_slots is None:
            return None
        if self._state_bodies is None:
            self._state_bodies = self.state_bodies(world)
        declared = dict(self.state_slots)
        extra = [role for role, bodies in self._state_bodies.items() if bodies and role not in declared]
        if extra:
            raise RuntimeError(f"{self.name}: bodies of role(s) {extra} have no slots in its state layout "
                               f"{self.state_slots}")
        rows = []
        for role, n in self.state_slots:
            bodies = self._state_bodies.get(role, [])
            if len(bodies) > n:
                raise RuntimeError(f"{self.name}: {len(bodies)} {role} bodies, but its state layout has {n} slots")
            block = gt_state.empty_state(n)
            for k, body in enumerate(bodies):
                x, y, yaw = planar_pose(world, body)
                size = world.extent(body)
                if size is None:
                    raise RuntimeError(f"{self.name}: body {body} ({role}) has no recorded extent "
                                       "(register it with world.add_body(..., extent=...))")
                if geometry.in_workspace((x, y)):
                    block[k] = gt_state.state_row(x, y, yaw, size)
            rows.append(block)
        return np.concatenate(rows) if rows else gt_state.empty_state(0)

    # ---------------------------------------------------------------- reward
    def goal_score(self, world, goal: Goal) -> float:
        """The current score of ``goal`` in [0, goal.max_reward]."""
        if goal.metric == "zone":
            return goal.max_reward * self._zone_share(world, goal)
        n = len(goal.objects)
        hits = 0
        for i, obj in enumerate(goal.objects):
            pose = planar_pose(world, obj)
            if any(is_match(pose, goal.targets[j], goal.symmetries[i], goal.pos_eps, goal.rot_eps)
                   for j in np.flatnonzero(goal.matches[i])):
                hits += 1
        return goal.max_reward * hits / n

    def _zone_share(self, world, goal: Goal) -> float:
        """Share of the goal objects' grid points inside the zone (missing objects: outside)."""
        inside = total = 0
        zx, zy = goal.zone_size[0] / 2, goal.zone_size[1] / 2
        to_zone = inverse(goal.zone_pose)
        for obj in goal.objects:
            size = self.sizes[obj]
            axes = [(np.arange(k) + 0.5) * s / k - s / 2
                    for s in size for k in [max(1, int(round(s / ZONE_POINT_SPACING)))]]
            pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            total += len(pts)
            try:
                pos, quat = world.pose(obj)
            except Exception:  # not spawned yet
                continue
            rot = np.array(world.p.getMatrixFromQuaternion(quat)).reshape(3, 3)
            xyz = pts @ rot.T + pos
            c, s = math.cos(to_zone[2]), math.sin(to_zone[2])
            lx = to_zone[0] + c * xyz[:, 0] - s * xyz[:, 1]
            ly = to_zone[1] + s * xyz[:, 0] + c * xyz[:, 1]
            inside += int(np.sum((np.abs(lx) < zx) & (np.abs(ly) < zy) & (xyz[:, 2] < 0.3)))
        return inside / max(total, 1)

    def reward(self, world) -> tuple[float, dict]:
        """Change of the episode total since the last call, and details.

        Scores ``goals[0]`` only; a goal within 0.01 of its ``max_reward`` is popped
        and banked in ``progress``.
        """
        if not self.goals:
            return 0.0, {"score": 0.0, "goals_left": 0, "total": self.total}
        goal = self.goals[0]
        score = self.goal_score(world, goal)
        delta = self.progress + score - self.total
        self.total = self.progress + score
        if abs(goal.max_reward - score) < 0.01:
            self.progress += goal.max_reward
            self.goals.pop(0)
        return float(delta), {"score": float(score), "goals_left": len(self.goals), "total": self.total}

    def done(self) -> bool:
        """True when every goal is met or the total reward exceeds 0.99."""
        return not self.goals or self.total > 0.99

    # ---------------------------------------------------------------- oracle
    def oracle(self, world, rng: np.random.Generator):
        """The expert's next action ``{"pick": (x, y, 0), "place": (x, y, theta)}`` or ``None``.

        Ravens' oracle: among the unmatched objects of ``goals[0]`` take the one whose
        nearest allowed target is farthest away and that is visible from above; pick
        at a random visible pixel of it (away from its edge when possible) with the
        tool at yaw 0, and place it so that it lands exactly on that target. Among
        targets equally near, and among the equivalent yaws of a symmetric object, the
        one needing the least rotation is used. ``None`` if nothing is left or the
        object is hidden. Zone goals are served through their ``targets`` (the slots
        the objects are meant for); a zone goal without targets has no oracle here.
        """
        if not self.goals:
            return None
        return self.goal_oracle(world, rng, self.goals[0])

    def goal_oracle(self, world, rng: np.random.Generator, goal: Goal):
        """:meth:`oracle` for ``goal`` (tasks may pass a variant of ``goals[0]``)."""
        if len(goal.targets) == 0:
            return None
        poses = [planar_pose(world, obj) for obj in goal.objects]
        matches = goal.matches.copy()
        done = np.zeros(len(poses), dtype=bool)
        for i, pose in enumerate(poses):  # leave already placed objects (and their targets)
            for j in np.flatnonzero(goal.matches[i]):
                if is_match(pose, goal.targets[j], goal.symmetries[i], goal.pos_eps, goal.rot_eps):
                    done[i] = True
                    if not goal.replace:
                        matches[:, j] = False
                    break
        candidates = []  # (distance to nearest target, object index, target pose)
        for i, pose in enumerate(poses):
            allowed = np.flatnonzero(matches[i])
            if done[i] or len(allowed) == 0:
                continue
            targets = goal.targets[allowed]
            dists = np.hypot(targets[:, 0] - pose[0], targets[:, 1] - pose[1])
            near = targets[dists <= dists.min() + 1e-3]
            turns = [abs(symmetric_yaw_error(pose[2], t[2], goal.symmetries[i])) for t in near]
            candidates.append((dists.min(), i, near[int(np.argmin(turns))]))
        if not candidates:
            return None
        segmentation = self.segmentation(world)
        for _, i, target in sorted(candidates, key=lambda c: -c[0]):
            pixels = self.pick_pixels(world, goal.objects[i], segmentation == goal.objects[i])
            if len(pixels):
                break
        else:
            return None
        return self.place_action(rng, pixels, poses[i], target, goal.symmetries[i], goal.rotations)

    @staticmethod
    def segmentation(world) -> np.ndarray:
        """Body ids seen from above, (320, 160) int32 (-1: the table)."""
        from etn.sim.camera import render

        return render(world)["segmentation"]

    def pick_pixels(self, world, body: int, mask: np.ndarray) -> np.ndarray:
        """(u, v) heightmap cells where the oracle may pick ``body``, seen as ``mask``:
        by default its visible cells at least 1 cm inside its outline (or the most
        interior ones). Tasks override this where some of them are bad grasps."""
        return _pick_pixels(mask)

    @staticmethod
    def place_action(rng: np.random.Generator, pixels, obj, target, symmetry: float = 2 * math.pi,
                     rotations: bool = True) -> dict[str, np.ndarray]:
        """The pick-and-place that lands an object at planar pose ``obj`` on ``target``.

        Picks at a random cell of ``pixels`` with the tool at yaw 0; the place keeps the
        grasp offset. With ``rotations`` the object turns to the equivalent (modulo
        ``symmetry``) target yaw nearest its own, else it keeps its yaw.
        """
        u, v = pixels[rng.integers(len(pixels))]
        pick = np.array([*geometry.pixel_to_world((u, v)), 0.0])
        if rotations:  # the equivalent target yaw nearest the object's yaw
            target = np.array([target[0], target[1], obj[2] + symmetric_yaw_error(obj[2], target[2], symmetry)])
        else:
            target = np.array([target[0], target[1], obj[2]])
        place = compose(target, inverse(compose(inverse(pick), obj)))
        place[2] = geometry.wrap_angle(place[2])
        lo, hi = geometry.BOUNDS[:2, 0], geometry.BOUNDS[:2, 1]
        pick[:2], place[:2] = np.clip(pick[:2], lo, hi), np.clip(place[:2], lo, hi)
        return {"pick": pick.astype(np.float32), "place": place.astype(np.float32)}


def _pick_pixels(mask: np.ndarray) -> np.ndarray:
    """(u, v) pixels of ``mask`` to pick at: those at least 1 cm inside the object's
    visible outline, else the most interior ones available."""
    for r in (3, 2, 1, 0):
        inner = ndimage.binary_erosion(mask, np.ones((2 * r + 1, 2 * r + 1)), border_value=0) if r else mask
        if inner.any():
            return np.argwhere(inner)
    return np.zeros((0, 2), dtype=np.int64)
