"""One PyBullet physics world: ground, robot, effector and a registry of bodies.

Each :class:`World` owns its own PyBullet client in DIRECT mode (through
``pybullet_utils.bullet_client.BulletClient``), so several worlds can live in
one process without sharing state. Task code talks to PyBullet through
``world.p`` and never through the global ``pybullet`` module.

Frames: world metres, z up, the table top (ground) at z = 0, quaternions in
PyBullet's (x, y, z, w) order.

All motion is bounded in *simulated steps*; nothing here looks at wall-clock
time, so results do not depend on machine speed.
"""

from __future__ import annotations

import numpy as np
import pybullet
import pybullet_data

from etn.sim._quiet import quiet_client
from etn.sim.effectors import Effector, Suction
from etn.sim.gripper import ParallelGripper
from etn.sim.spatula import Spatula

#: Body kinds accepted by :meth:`World.add_body`.
KINDS = ("rigid", "fixed", "deformable")
#: Table colour: a neutral dark grey, as in Ravens' workspace.
TABLE_RGBA = (0.2, 0.2, 0.2, 1.0)
#: A body counts as at rest below this linear speed (m/s), as in Ravens.
REST_SPEED = 0.005
#: :meth:`World.sleep_resting` puts rigid bodies slower than this (m/s, rad/s) to sleep.
SLEEP_SPEED, SLEEP_SPIN = 0.005, 0.5
#: PyBullet's contact-breaking threshold (m): Bullet grows the bounding boxes of bodies by it
#: for the broad phase (and scales each contact manifold's breaking distance by it). Bullet's default,
#: 0.02, is twice the edge of a sweeping-piles cube, so in a heap every cube is paired with
#: a dozen neighbours; at 5 mm a step of an awake 50-cube heap costs 0.33 ms instead of
#: 0.60 (same contacts), and an oracle episode 25-40% less on the cluttered tasks
#: (sweeping-piles, assembling-kits, palletizing-boxes) with the same oracle success.
#: 5 mm is more than the 2 mm a body at 1 m/s moves per 480 Hz step; 2 mm already let
#: heaps of cubes jitter without settling. It is a process-wide Bullet global, not a
#: per-client setting: every reset sets it again (and ``etn.bench.sim``'s Ravens model,
#: which runs under Bullet's default, restores it).
CONTACT_THRESHOLD = 0.005
#: PyBullet's default constraint-solver iterations per step.
DEFAULT_SOLVER_ITERATIONS = 50


#: Effector name (a task's ``effector``) -> its :class:`etn.sim.effectors.Effector` class.
EFFECTORS: dict[str, type[Effector]] = {"suction": Suction, "gripper": ParallelGripper, "spatula": Spatula}


class World:
    """A physics world with a ground plane at z = 0 and (optionally) a robot.

    ``REBUILD_EVERY``: resets that keep the robot between two full rebuilds (see :meth:`reset`).

    Args:
        hz: simulation rate; one :meth:`step` advances 1/hz seconds.
        effector: ``"suction"`` for a Panda with a suction cup, or ``None``
            for a scene-only world without a robot (handy for fast scene tests).
        solver_iterations: PyBullet's constraint-solver iterations per step (None: the
            effector's ``SOLVER_ITERATIONS`` if it declares one, else PyBullet's default,
            50); a task may declare fewer (see ``Task.solver_iterations``).

    Attributes:
        p: the world's own bullet client (use it instead of ``pybullet``).
        robot: the :class:`etn.sim.robot.Panda`, or ``None``.
        effector: the :class:`etn.sim.effectors.Effector`, or ``None``.
        ground_id: body id of the ground plane.
        camera_hidden_ids: bodies the heightmap camera skips (the robot and its
            effector; see ``etn.sim.camera``).
        steps: number of simulation steps taken since the last :meth:`reset`.
    """

    REBUILD_EVERY = 100

    def __init__(self, hz: int = 480, effector: str | None = "suction", solver_iterations: int | None = None):
        if effector is not None and effector not in EFFECTORS:
            raise ValueError(f"unknown effector {effector!r}; valid: {', '.join(EFFECTORS)} or None")
        if solver_iterations is not None and int(solver_iterations) < 1:
            raise ValueError(f"solver_iterations must be >= 1 or None, got {solver_iterations!r}")
        self.hz = int(hz)
        self.solver_iterations = None if solver_iterations is None else int(solver_iterations)
        self.effector_name = effector
        self._effector_class = None if effector is None else EFFECTORS[effector]
        self.p = quiet_client()
        self.p.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.robot = None
        self.effector = None
        self.ground_id = -1
        self.steps = 0
        self._kinds: dict[int, str] = {}
        self._extents: dict[int, tuple[float, float, float]] = {}
        self.camera_hidden_ids: list[int] = []
        self._kinematics = None  # the robot's IK client, kept across resets
        self._soft_resets = 0
        self.rebuilds = -1  # full rebuilds after the first build
        self.reset()

    # ------------------------------------------------------------------ scene
    def reset(self) -> None:
        """Empty the scene, then add the ground, the robot at home and the effector.

        The first reset builds everything; later ones keep the ground, the robot and
        its effector (loading the Panda's meshes is most of a rebuild's cost) and
        remove everything else: every other body and constraint, newest first (so
        PyBullet hands the same ids out again in the same order). The robot is then
        teleported to its stored home posture with zero velocity, so every episode
        starts from the same state (tests/sim/test_world.py checks that an episode
        is bit-for-bit the same in a fresh world and in a reused one). PyBullet keeps
        the shapes of removed bodies, so every ``REBUILD_EVERY`` resets the world is
        rebuilt from scratch anyway, which bounds the memory (it cannot change an
        episode, as a fresh world plays it identically).
        """
        if self.robot is not None and self.effector is not None and self._soft_resets < self.REBUILD_EVERY:
            self._soft_resets += 1
            self.apply_physics()  # the contact threshold is process-wide: set it again
            self._clear_scene()
            return
        self._soft_resets = 0
        self.rebuilds += 1
        p = self.p
        p.resetSimulation()
        p.setGravity(0.0, 0.0, -9.8)
        p.setTimeStep(1.0 / self.hz)
        self.apply_physics()
        self._kinds = {}
        self._extents = {}
        self.camera_hidden_ids = []
        self.steps = 0
        self.ground_id = self._make_ground()
        self.robot = None
        self.effector = None
        if self.effector_name is not None:
            # Imported here because robot/effector modules take a World as argument.
            from etn.sim.robot import Panda

            self.robot = Panda(self, kinematics=self._kinematics)
            self._kinematics = self.robot.kin
            self.effector = self._effector_class(self, self.robot)  # sets robot.tool_length
            if not self.robot.go_home():
                raise RuntimeError("the robot could not reach its home pose")
            self.effector.snap()
        self._keep_bodies = {self.ground_id, *self._infrastructure()}
        self._keep_constraints = set(self._infrastructure_constraints())

    def apply_physics(self) -> None:
        """Set this world's engine parameters: its solver iterations (see the constructor),
        sorted overlapping pairs (without them the solver's order, and so a chaotic scene
        such as the rope's collapse, depends on what the world simulated before) and the
        process-wide ``CONTACT_THRESHOLD``. :meth:`reset` calls it; so does whoever changed
        them for a while (``etn.bench.sim``'s Ravens model runs under PyBullet's defaults)."""
        iterations = (self.solver_iterations or getattr(self._effector_class, "SOLVER_ITERATIONS", None)
                      or DEFAULT_SOLVER_ITERATIONS)
        self.p.setPhysicsEngineParameter(numSolverIterations=iterations, deterministicOverlappingPairs=1,
                                         contactBreakingThreshold=CONTACT_THRESHOLD)

    def _infrastructure(self) -> list[int]:
        if self.robot is None:
            return []
        return [self.robot.pedestal, self.robot.body, *self.effector.bodies()]

    def _infrastructure_constraints(self) -> list[int]:
        return [] if self.effector is None else list(self.effector.constraints())

    def _clear_scene(self) -> None:
        """Remove every body and constraint but the ground and the robot; robot home."""
        p = self.p
        self.effector.release()
        constraints = [p.getConstraintUniqueId(i) for i in range(p.getNumConstraints())]
        for c in sorted(constraints, reverse=True):
            if c not in self._keep_constraints:
                p.removeConstraint(c)
        bodies = [p.getBodyUniqueId(i) for i in range(p.getNumBodies())]
        for b in sorted(bodies, reverse=True):
            if b not in self._keep_bodies:
                p.removeBody(b)
        self._kinds = {}
        self._extents = {}
        self.camera_hidden_ids = [self.robot.body, *self.effector.bodies()]
        self.steps = 0
        body = self.robot.body
        for joint in range(7, p.getNumJoints(body)):  # the (unused) fingers drift a little
            if p.getJointInfo(body, joint)[2] != p.JOINT_FIXED:
                p.resetJointState(body, joint, 0.0, 0.0)
        if not self.robot.go_home():
            raise RuntimeError("the robot could not reach its home pose")
        self.effector.snap()

    def _make_ground(self) -> int:
        """An infinite collision plane at exactly z = 0 (exact resting heights).

        It has no visual shape: the camera paints every pixel where nothing is
        drawn in ``TABLE_RGBA`` at height 0, which is what a flat table at z = 0
        would render, at a fraction of the cost of shading a full-screen quad.
        """
        p = self.p
        col = p.createCollisionShape(p.GEOM_PLANE)
        # A transparent stand-in visual: without any visual shape, PyBullet would
        # render the collision plane itself.
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.01] * 3, rgbaColor=[0, 0, 0, 0])
        body = p.createMultiBody(0, col, vis, basePosition=[0, 0, 0])
        p.changeDynamics(body, -1, lateralFriction=1.0)
        return body

    def add_body(self, body_id: int, kind: str = "rigid", extent=None) -> int:
        """Register ``body_id`` as ``kind`` ("rigid", "fixed" or "deformable"); returns it.

        Only rigid bodies can be picked by the suction and are waited on by :meth:`settle`.
        ``extent``: the body's full extents (sx, sy, sz) in m in its own frame
        (``etn.sim.objects.extent`` of its parts), reported by :meth:`extent`.
        """
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
        self._kinds[int(body_id)] = kind
        if extent is not None:
            self._extents[int(body_id)] = tuple(float(e) for e in extent)
        return int(body_id)

    def extent(self, body_id: int) -> tuple[float, float, float] | None:
        """Full extents (sx, sy, sz) in m of a body's bounding box in its own frame, as given to
        :meth:`add_body` (every ``make_body`` body has one), else ``None``."""
        return self._extents.get(int(body_id))

    def forget_body(self, body_id: int) -> None:
        """Stop treating ``body_id`` as a scene object (a part of the robot or its tool: not
        waited on by :meth:`settle`, not picked, not reported); unknown ids are ignored."""
        self._kinds.pop(int(body_id), None)
        self._extents.pop(int(body_id), None)

    def kind(self, body_id: int) -> str | None:
        """The registered kind of ``body_id``, or ``None`` if it is not registered."""
        return self._kinds.get(int(body_id))

    @property
    def rigid_ids(self) -> list[int]:
        return [b for b, k in self._kinds.items() if k == "rigid"]

    @property
    def fixed_ids(self) -> list[int]:
        return [b for b, k in self._kinds.items() if k == "fixed"]

    @property
    def deformable_ids(self) -> list[int]:
        return [b for b, k in self._kinds.items() if k == "deformable"]

    def pose(self, body_id: int) -> tuple[np.ndarray, np.ndarray]:
        """World pose of a body's base: (xyz (3,) in m, quaternion xyzw (4,))."""
        pos, quat = self.p.getBasePositionAndOrientation(int(body_id))
        return np.array(pos), np.array(quat)

    # --------------------------------------------------------------- dynamics
    def step(self, n: int = 1) -> None:
        """Advance the simulation by ``n`` steps of 1/hz s."""
        cid = self.p._client
        for _ in range(int(n)):
            pybullet.stepSimulation(physicsClientId=cid)
        self.steps += int(n)

    def is_at_rest(self, speed: float = REST_SPEED) -> bool:
        """True if every rigid body's linear speed is below ``speed`` (m/s)."""
        cid, limit = self.p._client, speed * speed
        for b, kind in self._kinds.items():
            if kind == "rigid":
                v = pybullet.getBaseVelocity(b, physicsClientId=cid)[0]
                if v[0] * v[0] + v[1] * v[1] + v[2] * v[2] >= limit:
                    return False
        return True

    def sleep_resting(self, speed: float = SLEEP_SPEED, spin: float = SLEEP_SPIN) -> int:
        """Put every rigid body slower than ``speed`` (m/s) and ``spin`` (rad/s) to sleep,
        its velocity zeroed; returns how many. Returns 0 at once without a robot.

        Why: resting bodies in contact (stacked disks, boxes on a pallet) are most of a
        step's cost -- PyBullet solves their hundreds of contact points every step, 50
        iterations each, while they do not move. A sleeping body costs next to nothing
        and PyBullet wakes it (its whole island) as soon as an awake body's bounding box,
        grown by the contact threshold (``CONTACT_THRESHOLD``), overlaps its own (the arm, the cup, the held
        object, a falling neighbour), so it still reacts to everything that reaches it.
        ``EtnEnv`` calls this whenever its scene has settled (so before each motion), as
        sweeping-piles does for its cubes.
        """
        if self.robot is None:
            return 0
        p, cid = self.p, self.p._client
        v2, w2, n = speed * speed, spin * spin, 0
        # Bodies joined by constraints (a rope's beads, a held object) are left awake: a
        # constraint keeps their island awake anyway.
        joined = set()
        for i in range(p.getNumConstraints()):
            info = p.getConstraintInfo(p.getConstraintUniqueId(i))
            joined.update((info[0], info[2]))
        for b, kind in self._kinds.items():
            if kind != "rigid" or b in joined:
                continue
            v, w = pybullet.getBaseVelocity(b, physicsClientId=cid)
            if (v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < v2 and w[0] * w[0] + w[1] * w[1] + w[2] * w[2] < w2
                    and p.getNumJoints(b) == 0):
                pybullet.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
                # PyBullet only lets bodies that may sleep fall asleep. Its own sleeping
                # (after 2 s below the threshold, a sum of squared velocities) is kept for
                # bodies at least as still as these.
                p.changeDynamics(b, -1, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                                 sleepThreshold=min(v2, w2))
                p.changeDynamics(b, -1, activationState=p.ACTIVATION_STATE_SLEEP)
                n += 1
        return n

    def settle(self, max_steps: int = 2000, speed: float = REST_SPEED) -> bool:
        """Step until every rigid body moves slower than ``speed`` m/s.

        Returns False if they are still moving after ``max_steps`` steps.
        At least two steps are always taken: fresh contacts get resolved, and a body just
        woken from sleep (PyBullet wakes it during a step, and it has no velocity until the
        next) has started to move -- a teleported box would otherwise stay in mid-air.
        """
        for k in range(max(2, int(max_steps))):
            self.step()
            if k > 0 and self.is_at_rest(speed):
                return True
        return False

    def pick_place(self, pick, place) -> tuple[bool, str]:
        """Shortcut for :func:`etn.sim.primitives.pick_place` on this world."""
        from etn.sim.primitives import pick_place

        return pick_place(self, pick, place)

    def close(self) -> None:
        """Disconnect the physics client(s); the world is unusable afterwards."""
        if self._kinematics is not None:
            self._kinematics.close()
            self._kinematics = None
        try:
            self.p.disconnect()
        except pybullet.error:
            pass

    def __del__(self):
        self.close()
