"""The gymnasium environment around a task: ``EtnEnv("block-insertion")``.

Observation: ``{"color": uint8 (320, 160, 3), "depth": float32 (320, 160) heights above
the table (m), "pixel_size": float32 (), "bounds": float32 (3, 2)}``, the orthographic
heightmap of ``etn.sim.camera`` (conventions in ``etn.geometry``).

Action: ``{"pick": (x, y, theta), "place": (x, y, theta)}`` in world metres and radians;
x in [0.25, 0.75], y in [-0.5, 0.5], theta is wrapped to [-pi, pi). The held object turns
by ``place.theta - pick.theta``.

Episodes. ``reset(seed=s)`` rebuilds the identical scene for the same ``s`` (only
``numpy.random.default_rng(s)`` is used, never the global RNG; a reset without a seed
draws ``s`` from the env's seeded generator and reports it in ``info["seed"]``). The
benchmark's convention is even seeds for training demonstrations and odd seeds for
testing; the env does not enforce it. Each ``step`` runs one motion primitive, waits
for the scene to settle and returns the task's reward *delta* (Ravens' partial credit;
an episode's deltas sum to its score in [0, 1], and a delta can be negative).
``terminated`` is true when the task is done or a motion failed (then the reward is 0
and ``info["failure"]`` says why); ``truncated`` when ``task.max_steps`` steps were taken.

``info`` always has ``task``, ``seed``, ``total_reward`` (the episode's score so far) and
``step``; after a step also ``motion`` (what the primitive did: "placed", "nothing
grasped", ...), ``score`` and ``goals_left``, or ``failure``. Tasks with a ground-truth
state layout (``Task.state_slots``: all of them) add ``state``: the poses and sizes of the task's objects,
fixtures and distractors (``etn.state``; float32 (S, 8), S fixed per task). It is in ``info``,
not in the observation: it is the simulator's privileged knowledge, not what a robot's cameras
see; the evaluation loop hands it to the GT-state policies as ``obs["state"]``.

:meth:`EtnEnv.oracle_action` gives the expert's action for the current state, drawing its
random choices from a generator seeded by the episode's seed: same seed, same demo.

Gymnasium ids ``etn/<TaskName>-v0`` (e.g. ``etn/BlockInsertion-v0``) are registered by
:func:`register_envs`, which ``import etn`` calls.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

import gymnasium
import numpy as np
from gymnasium import spaces

from etn import geometry
from etn.tasks.registry import make_task, task_names

# The simulator (pybullet) is imported when an env is made, so that ``import etn``,
# which registers the ids, stays light.

ACTION_KEYS = ("pick", "place")
#: Highest height a heightmap cell can report (the camera clips at the bounds' top), m.
MAX_HEIGHT = float(geometry.BOUNDS[2, 1])
#: Observation cameras of ``EtnEnv`` (see its ``camera`` argument).
CAMERAS = ("orthographic", "fused")
#: Names the fused observations (stored with demonstrations made with them).
FUSED_RENDERER = "etn.perception/fused-realsense-d415-v1"
#: Put the bodies at rest to sleep once the scene has settled, so before each motion
#: (``etn.sim.world.World.sleep_resting``; EtnEnv._come_to_rest).
SLEEP_RESTING = True


def gym_id(task: str) -> str:
    """Gymnasium id of a task name: ``"block-insertion"`` -> ``"etn/BlockInsertion-v0"``."""
    return "etn/" + "".join(part.capitalize() for part in re.split(r"[-_]", task)) + "-v0"


class EtnEnv(gymnasium.Env):
    """One benchmark task in its own PyBullet world (see the module docstring).

    Args:
        task: a task name from :func:`etn.tasks.task_names`.
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns the colour heightmap).
        hz: simulation rate (Ravens' demos and tests use 480).
        split: ``"train"`` or ``"test"``: the task's mode (as Ravens' ``task.mode``; assembling-kits
            draws other shapes for ``"test"``). Use ``"test"`` to evaluate on test seeds.
        camera: ``"orthographic"`` (the exact heightmap, ``etn.sim.camera.HeightmapCamera``) or
            ``"fused"``: three perspective RGB-D views (Ravens' RealSense D415 poses,
            ``etn.sim.camera.realsense_d415_views``) fused by ``etn.perception`` (unseen cells
            filled from their neighbours), what a real multi-camera setup gives.
        depth_noise: standard deviation (m) of Gaussian noise added to each fused view's depth
            pixels (``camera="fused"`` only), drawn from the episode's seed.

    Attributes:
        task: the :class:`etn.tasks.Task`; ``world``: the :class:`etn.sim.World`.
        max_steps: the task's step limit.
        renderer: names the observations' renderer (``etn.sim.camera.RENDERER``).

    With :meth:`oracle_action`, it is an ``etn.demos.DemoEnv``: the demonstration
    generator's environment.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, task: str, render_mode: str | None = None, hz: int = 480, split: str = "train",
                 camera: str = "orthographic", depth_noise: float = 0.0):
        if split not in ("train", "test"):
            raise ValueError(f"split must be 'train' or 'test', got {split!r}")
        if camera not in CAMERAS:
            raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {camera!r}")
        if not (math.isfinite(depth_noise) and depth_noise >= 0) or (depth_noise and camera != "fused"):
            raise ValueError(f"depth_noise must be a finite value >= 0, and only with camera='fused'; got "
                             f"{depth_noise!r} with camera={camera!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        self.task = make_task(task)
        self.task.mode = split
        self.task_name = self.task.name
        self.max_steps = int(self.task.max_steps)
        self.render_mode = render_mode
        from etn.sim.camera import RENDERER
        from etn.sim.world import World

        self.camera, self.depth_noise = camera, float(depth_noise)
        self._views = None  # the fused camera's PerspectiveCameras, built on first use
        self._noise_rng = np.random.default_rng(0)
        #: Identifies the observation renderer (stored with demonstrations).
        self.renderer = RENDERER if camera == "orthographic" else (
            FUSED_RENDERER + (f"+depth-noise-{self.depth_noise:g}m" if self.depth_noise else ""))
        self.world = World(hz=hz, effector=self.task.effector, solver_iterations=self.task.solver_iterations)
        self._sleeps = SLEEP_RESTING and self.task.effector == "suction"
        self._bounds = geometry.BOUNDS.astype(np.float32)
        rows, cols = geometry.HEIGHTMAP_SHAPE
        image = {
            "color": spaces.Box(0, 255, (rows, cols, 3), dtype=np.uint8),
            "depth": spaces.Box(0.0, MAX_HEIGHT + 0.02, (rows, cols), dtype=np.float32),
        }
        #: goal-conditioned tasks add ``obs["goal"] = {"color", "depth"}``, the goal image
        self.goal_conditioned = bool(self.task.goal_conditioned)
        self.observation_space = spaces.Dict({
            **image,
            "pixel_size": spaces.Box(0.0, 1.0, (), dtype=np.float32),
            "bounds": spaces.Box(-10.0, 10.0, (3, 2), dtype=np.float32),
            **({"goal": spaces.Dict(dict(image))} if self.goal_conditioned else {}),
        })
        self._goal: dict[str, np.ndarray] | None = None
        low = np.array([geometry.BOUNDS[0, 0], geometry.BOUNDS[1, 0], -math.pi], dtype=np.float32)
        high = np.array([geometry.BOUNDS[0, 1], geometry.BOUNDS[1, 1], math.pi], dtype=np.float32)
        self.action_space = spaces.Dict({k: spaces.Box(low, high, dtype=np.float32) for k in ACTION_KEYS})
        self._seed: int | None = None
        self._steps = 0
        self._last: dict[str, np.ndarray] | None = None
        self._oracle_rng = np.random.default_rng(0)
        self._closed = False

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:  # continue the env's generator, but keep the episode reproducible
            seed = int(self.np_random.integers(2**31 - 1))
        self._seed = int(seed)
        self._steps = 0
        self.world.reset()
        self.task.reset(self.world, np.random.default_rng(self._seed))
        self._come_to_rest()
        # The oracle has its own stream, derived from the seed, so demos are reproducible.
        self._oracle_rng = np.random.default_rng([self._seed, 1])
        self._noise_rng = np.random.default_rng([self._seed, 2])
        self._goal = self._render_goal() if self.goal_conditioned else None
        return self._observe(), self._info()

    def step(self, action):
        if self._last is None:
            raise RuntimeError("call reset() before step()")
        pick, place = parse_action(action)
        ok, motion = self._run_primitive(pick, place)
        self._steps += 1
        if ok:
            self._come_to_rest()
            reward, details = self.task.reward(self.world)
            if self.task.after_step(self.world):  # the task changed the scene (a new box spawned)
                self._come_to_rest()
            details = {"motion": motion, "score": details["score"], "goals_left": details["goals_left"]}
            terminated = self.task.done()
        else:
            reward, details, terminated = 0.0, {"failure": motion}, True
        truncated = self._steps >= self.max_steps
        return self._observe(), float(reward), bool(terminated), bool(truncated), self._info(**details)

    def oracle_action(self):
        """The task oracle's action for the current state, or ``None`` when it has none.

        Its random choices come from a generator seeded by the episode's seed, so the
        same seed gives the same demonstration.
        """
        if self._last is None:
            raise RuntimeError("call reset() before oracle_action()")
        return self.task.oracle(self.world, self._oracle_rng)

    def render(self):
        """The colour heightmap (uint8 (320, 160, 3)) in ``"rgb_array"`` mode, else ``None``."""
        if self.render_mode != "rgb_array":
            return None
        if self._last is None:
            self._observe()
        return self._last["color"].copy()

    def close(self):
        if not self._closed:
            self._closed = True
            self.world.close()

    # ------------------------------------------------------------------ internals
    def _come_to_rest(self) -> None:
        """Settle the scene, then put the resting bodies to sleep (World.sleep_resting): asleep,
        they cost nothing until touched -- through the next motion, or while a box the task
        has just added settles. Only with the suction cup, a body of its own that wakes what
        it nears: the gripper's fingers, links of the fixed-base arm, were seen not to wake a
        sleeping box (no grasp)."""
        self.world.settle()
        if self._sleeps:
            self.world.sleep_resting()

    def _run_primitive(self, pick, place) -> tuple[bool, str]:
        """Run the task's primitive: (ok, what happened or why it failed)."""
        try:
            ok, reason = self.task.primitive(self.world, pick, place)
        except Exception as err:  # a broken motion must end the episode, not the caller
            return False, f"{type(err).__name__}: {err}"
        return bool(ok), str(reason or ("done" if ok else "motion failed"))

    def _observe(self) -> dict[str, np.ndarray]:
        self._last = self._render()
        obs = {
            "color": self._last["color"].copy(),
            "depth": self._last["depth"].copy(),
            "pixel_size": np.array(geometry.PIXEL_SIZE, dtype=np.float32),
            "bounds": self._bounds.copy(),
        }
        if self._goal is not None:
            obs["goal"] = {"color": self._goal["color"].copy(), "depth": self._goal["depth"].copy()}
        return obs

    def _render(self) -> dict[str, np.ndarray]:
        from etn.sim import camera

        return camera.render(self.world) if self.camera == "orthographic" else self._fused()

    def _render_goal(self) -> dict[str, np.ndarray]:
        """The goal image, as a user makes one: the task's goal arrangement built in the scene
        (bodies moved to their goal poses, flat, at their goal heights), rendered with the
        observation camera, then every body put back where it rested. Nothing else (no
        marks, no target bodies) is drawn into it."""
        p = self.world.p
        saved = [(body, *p.getBasePositionAndOrientation(body)) for body, _, _ in self.task.goal_arrangement]
        try:
            for body, (x, y, yaw), height in self.task.goal_arrangement:
                z = p.getBasePositionAndOrientation(body)[0][2] if height is None else height
                p.resetBasePositionAndOrientation(body, (float(x), float(y), float(z)),
                                                  p.getQuaternionFromEuler((0.0, 0.0, float(yaw))))
            image = self._render()
        finally:
            for body, position, orientation in saved:
                p.resetBasePositionAndOrientation(body, position, orientation)
                p.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0))
        return {"color": image["color"], "depth": image["depth"]}

    def _fused(self) -> dict[str, np.ndarray]:
        from etn.perception import heightmap_from_cameras
        from etn.sim.camera import PerspectiveCamera, realsense_d415_views

        if self._views is None:
            self._views = [PerspectiveCamera(spec) for spec in realsense_d415_views()]
        images = [view.render(self.world) for view in self._views]
        depths = [im["depth"] for im in images]
        if self.depth_noise:
            depths = [np.where(d > 0, d + self._noise_rng.normal(0.0, self.depth_noise, d.shape), 0.0)
                      for d in depths]
        return heightmap_from_cameras([im["color"] for im in images], depths, [v.k for v in self._views],
                                      [v.t for v in self._views], fill=True)

    def _info(self, **extra) -> dict:
        info = {"task": self.task_name, "seed": self._seed, "total_reward": float(self.task.total),
                "step": self._steps, **extra}
        state = self.task.state(self.world)
        if state is not None:
            info["state"] = state
        return info


def parse_action(action) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Validate an action dict; returns (pick, place) with theta wrapped to [-pi, pi).

    Raises ValueError naming the problem and the offending value.
    """
    if not isinstance(action, Mapping):
        raise ValueError(f"action must be a dict with keys 'pick' and 'place', got {type(action).__name__}: "
                         f"{action!r}")
    missing = [k for k in ACTION_KEYS if k not in action]
    extra = [k for k in action if k not in ACTION_KEYS]
    if missing or extra:
        raise ValueError(f"action must have exactly the keys 'pick' and 'place'; missing {missing}, "
                         f"unexpected {extra}")
    (x0, x1), (y0, y1) = geometry.BOUNDS[0], geometry.BOUNDS[1]
    out = []
    for key in ACTION_KEYS:
        try:
            a = np.asarray(action[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action[{key!r}] must be 3 numbers (x, y, theta), got {action[key]!r}") from None
        if a.shape != (3,):
            raise ValueError(f"action[{key!r}] must have shape (3,) = (x, y, theta), got shape {a.shape}: "
                             f"{a.tolist()}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action[{key!r}] must be finite, got {a.tolist()}")
        x, y, theta = (float(c) for c in a)
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            raise ValueError(f"action[{key!r}] position ({x:.4f}, {y:.4f}) is outside the workspace "
                             f"x in [{x0}, {x1}], y in [{y0}, {y1}]")
        out.append((x, y, geometry.wrap_angle(theta)))
    return out[0], out[1]


def make_env(task: str, **kwargs) -> EtnEnv:
    """``EtnEnv(task, **kwargs)``, unwrapped (``oracle_action`` is directly available)."""
    return EtnEnv(task, **kwargs)


def register_envs() -> None:
    """Register ``etn/<TaskName>-v0`` for every task with gymnasium (idempotent)."""
    for name in task_names():
        env_id = gym_id(name)
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="etn.env:EtnEnv", kwargs={"task": name})
