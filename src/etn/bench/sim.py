"""Simulator benchmark: how fast the oracle's episodes run, how well the oracle does, and
what the same episodes would cost with Google Ravens' observations and motion schedule.

Our episodes
------------
``run`` makes one environment (its start-up is timed apart), then plays the oracle on
``episodes`` test seeds ``seed_start, seed_start + 2, ...`` exactly as the demonstration
generator does (``etn.demos.run_episode``): ``reset(seed)`` then ``oracle_action ->
step`` up to ``max_steps``. Episode time is the reset plus all steps (the oracle's
decisions included); nothing is written to disk. ``mean_sim_steps`` counts the physics
steps of an episode (reset included).

The Ravens cost model (a model, not a measurement of Google's code)
-------------------------------------------------------------------
Ravens itself cannot run here, so the comparison the project asks for (an oracle
episode at least 5x faster than Ravens on the same task and machine) is made against
a *model* of Ravens' per-episode cost, measured in the same run, on the same seeds'
scenes, with our robot, in a second environment of the same kind (so our episodes'
physics is untouched). Following Ravens' (google-research/ravens) ``environment.py``, ``cameras.py`` and
``tasks/primitives.py``, a modelled episode is:

* **Observations**: ``1 + n_actions`` of them (``reset()`` ends with a ``step()``
  that renders one, and every ``step(action)`` renders one, also on a timeout). One
  observation is what ``Environment._get_obs`` does: three 640 x 480 perspective
  images by PyBullet's TinyRenderer (``getCameraImage`` with ``shadow=1`` and the
  object-and-link segmentation flag; Ravens asks for ER_BULLET_HARDWARE_OPENGL,
  which under ``p.DIRECT`` without EGL is TinyRenderer) from the RealSense D415
  poses -- front (1.0, 0, 0.75) with Euler (pi/4, pi, -pi/2), left (0, 0.5, 0.75)
  with (pi/4.5, pi, pi/4), right (0, -0.5, 0.75) with (pi/4.5, pi, 3 pi/4) -- with
  fx = fy = 450, (cx, cy) = (320, 240), near 0.01 m and far 10 m, the robot visible,
  plus Ravens' conversion of colour and z-buffer to arrays. Ravens' ground
  (``plane/plane.urdf``, here pybullet_data's textured ``plane.urdf``) and its grey
  workspace (a 0.5 x 1 m visual box) are added to the model's scene as visual-only
  bodies, so the images show what Ravens' show.
* **Motion**: Ravens' ``PickPlace`` (height 0.32, speed 0.01; for manipulating-rope
  height 0.02 and speed 0.001, as Ravens' rope task sets them) played with our Panda
  and our suction cup: ``movej`` moves the joint targets by 0.01 rad per simulation
  step (the step's norm, towards the goal, from the joints' measured angles, one
  ``getJointState`` per joint as Ravens does) under POSITION_CONTROL with gain 1 and
  PyBullet's default motor force, until every joint is within 0.01 rad; ``movep`` is
  one ``calculateInverseKinematics`` (100 iterations, residual 1e-5, joint limits,
  the home posture as rest pose) and a ``movej``. The sequence: ``movep`` to 0.32 m
  above the pick, descend by one ``movep`` per 1 mm until the cup touches something,
  suction on, ``movep`` back up to 0.32 m; if something is held, descend from 0.32 m
  above the place (for the object's centre, as Ravens' place pose is) by one
  ``movep`` per 1 mm until the object touches something (the first of those moves
  carries it over), release, ``movep`` to 0.32 m above the place; then step until
  every rigid body is slower than 5 mm/s. Ravens' 5 s wall-clock ``movej`` timeout
  becomes a bound of 5 s of simulated time (2400 steps). Pushes (sweeping-piles) follow
  Ravens' ``push`` instead (``RavensModel.push``): ``movep`` to 0.31 m above the start,
  down, one ``movep`` at speed 0.003 per 1 cm of the push, up to 0.31 m, with our spatula.
  The motion runs under PyBullet's defaults, which Ravens keeps: 50 solver iterations
  and a 2 cm contact-breaking threshold (ours are smaller, ``etn.sim.world``).
* ``ravens_model_episode_s`` = the measured time of all the episode's observations
  + the measured wall time of its emulated motion (IK, Python control loop and
  physics). The model leaves out costs Ravens also has, so it *understates* Ravens'
  time: its ``reset()`` (``resetSimulation`` and reloading the UR5, plane and
  workspace URDFs), the oracle's own renders, and the UR5 being a different robot.
  Differences in the other direction: our Panda has 7 joints to Ravens' UR5's 6,
  and PyBullet's IK is run on it.
* The oracle's renders, reported apart (``ravens_model_oracle_renders``,
  ``ravens_model_episode_with_oracle_s``, ``speedup_vs_ravens_model_with_oracle``):
  Ravens' ``get_true_image`` renders its ``cameras.Oracle`` view (640 x 480,
  f = 630000 px, from (0.5, 0, 1000) looking down, near 999.7 m, far 1001 m, also
  through ``render_camera`` with ``shadow=1``) once per ``get_random_pose`` while
  building a scene (counted here as one per body the task creates) and once per
  oracle action. One such render is timed per modelled episode.

``speedup_vs_ravens_model`` = mean ``ravens_model_episode_s`` / mean of our episode
times on the same seeds. ``ravens_episodes`` (default: up to 5 of the seeds) bounds
the model's share of the run, as a modelled episode takes a few seconds.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from etn.demos import DEFAULT_ENV_FACTORY, SUCCESS_THRESHOLD, resolve_factory, run_episode
from etn.sim import moves
from etn.sim import push as our_push
from etn.sim.drag import pick_drag

__all__ = ["run", "print_result", "RavensModel", "ravens_model_episode"]

#: Ravens' agent cameras (``cameras.RealSenseD415``): position (m) and Euler angles (rad).
RAVENS_CAMERAS = (
    ((1.0, 0.0, 0.75), (math.pi / 4, math.pi, -math.pi / 2)),
    ((0.0, 0.5, 0.75), (math.pi / 4.5, math.pi, math.pi / 4)),
    ((0.0, -0.5, 0.75), (math.pi / 4.5, math.pi, 3 * math.pi / 4)),
)
RAVENS_IMAGE_SIZE = (480, 640)  # (H, W)
RAVENS_FOCAL = 450.0
RAVENS_ZRANGE = (0.01, 10.0)
#: Ravens' oracle camera (``cameras.Oracle``): pose, focal length (px), depth range (m).
RAVENS_ORACLE = ((0.5, 0.0, 1000.0), (0.0, math.pi, -math.pi / 2))
RAVENS_ORACLE_FOCAL = 63e4
RAVENS_ORACLE_ZRANGE = (999.7, 1001.0)
#: PickPlace: approach/retreat height (m), movej speed (rad per step), descent step (m).
RAVENS_HEIGHT = 0.32
RAVENS_SPEED = 0.01
RAVENS_DELTA = 0.001
#: Ravens' ``PickPlace(height, speed)`` per task primitive where it is not the default
#: (manipulating-rope: ``PickPlace(height=0.02, speed=0.001)``, our ``pick_drag``).
RAVENS_PICK_PLACE_ARGS = {pick_drag: (0.02, 0.001)}
#: PyBullet's default solver iterations and contact-breaking threshold (m), which Ravens keeps.
RAVENS_SOLVER_ITERATIONS = 50
RAVENS_CONTACT_THRESHOLD = 0.02
#: Ravens' 5 s movej timeout, as simulated steps at 480 Hz.
RAVENS_MOVEJ_STEPS = 2400
#: Bound on the number of 1 mm descent moves (1 m).
RAVENS_MAX_DESCENT = 1000
#: Push (sweeping-piles): height above the start and end (m), segment length (m), movej speed.
RAVENS_PUSH_HEIGHT, RAVENS_PUSH_STEP, RAVENS_PUSH_SPEED = 0.31, 0.01, 0.003
#: Default number of seeds that also get a modelled Ravens episode.
RAVENS_EPISODES = 5


def run(task: str = "block-insertion", episodes: int = 20, seed_start: int = 1, seed_step: int = 2,
        env_factory: str | Callable = DEFAULT_ENV_FACTORY, ravens_episodes: int | None = None) -> dict:
    """Time ``episodes`` oracle episodes of ``task`` on seeds ``seed_start, seed_start + seed_step, ...``.

    Returns a dict of scalars plus lists (``seeds``, ``rewards``, ...)::

        {"task": "block-insertion", "episodes": 20, "seed_start": 1,
         "episodes_per_s": 2.1,      # episodes / (sum of episode seconds)
         "mean_episode_s": 0.47,     # reset + all steps, per episode
         "mean_reset_s": 0.2, "mean_step_s": 0.27,   # per reset, per action (oracle included)
         "mean_reward": 1.0, "success_rate": 1.0,    # success: total reward > 0.99
         "mean_steps": 1.0, "env_init_s": 0.3, "wall_s": 9.7,
         "mean_sim_steps": 900.0,    # physics steps per episode (when the env has a world)
         # the Ravens cost model (module docstring), when the env has a robot:
         "ravens_model_episodes": 5, "ravens_model_episode_s": 3.1,
         "ravens_model_obs_s": 0.7, "ravens_model_obs_per_episode": 2.0,
         "ravens_model_motion_s": 1.7, "ravens_model_sim_steps": 2500.0,
         "ravens_model_success_rate": 1.0, "our_episode_s_same_seeds": 0.15,
         "speedup_vs_ravens_model": 20.0,
         "ravens_model_oracle_renders": 3.0, "ravens_model_oracle_render_s": 0.1,
         "ravens_model_episode_with_oracle_s": 3.4, "speedup_vs_ravens_model_with_oracle": 22.0,
         "seeds": [...], "rewards": [...]}

    ``ravens_episodes``: how many of the seeds (the first ones) also get a modelled Ravens
    episode, each right after ours (default ``min(episodes, 5)``; 0 turns the model off).

    ``etn.io.summary_line({k: v for k, v in result.items() if not isinstance(v, list)})`` gives the
    one line ``task=block-insertion episodes=20 seed_start=1 episodes_per_s=2.1 ...``.
    """
    episodes = int(episodes)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    n_model = min(episodes, RAVENS_EPISODES) if ravens_episodes is None else max(0, min(episodes, int(ravens_episodes)))
    wall0 = time.perf_counter()
    factory = resolve_factory(env_factory)
    split = "test" if seed_start % 2 else "train"
    t0 = time.perf_counter()
    env = factory(task, split)
    env_init_s = time.perf_counter() - t0
    model_env = None
    if n_model and _world_of(env) is not None and _world_of(env).robot is not None:
        model_env = factory(task, split)
    seeds = [int(seed_start) + k * int(seed_step) for k in range(episodes)]
    rewards, steps, reset_s, steps_s, sim_steps, model = [], [], [], [], [], []
    try:
        for k, seed in enumerate(seeds):
            result = run_episode(env, seed)
            rewards.append(result["total_reward"])
            steps.append(result["n_steps"])
            reset_s.append(result["reset_s"])
            steps_s.append(result["steps_s"])
            world = _world_of(env)
            if world is not None:
                sim_steps.append(world.steps)
            if model_env is not None and k < n_model:
                model.append(ravens_model_episode(model_env, seed, max_actions=result["n_steps"]))
    finally:
        for e in (env, model_env):
            close = getattr(e, "close", None)
            if close is not None:
                close()
    episode_s = np.add(reset_s, steps_s)
    total_steps = int(np.sum(steps))
    out = {
        "task": task,
        "episodes": episodes,
        "seed_start": int(seed_start),
        "episodes_per_s": float(episodes / episode_s.sum()) if episode_s.sum() > 0 else float("inf"),
        "mean_episode_s": float(episode_s.mean()),
        "mean_reset_s": float(np.mean(reset_s)),
        "mean_step_s": float(np.sum(steps_s) / total_steps) if total_steps else 0.0,
        "mean_reward": float(np.mean(rewards)),
        "success_rate": float(np.mean(np.asarray(rewards) > SUCCESS_THRESHOLD)),
        "mean_steps": float(np.mean(steps)),
        "env_init_s": float(env_init_s),
    }
    if sim_steps:
        out["mean_sim_steps"] = float(np.mean(sim_steps))
    if model:
        ours = float(np.mean(episode_s[:len(model)]))
        ravens = float(np.mean([m["episode_s"] for m in model]))
        n_obs = np.sum([m["observations"] for m in model])
        out.update({
            "ravens_model_episodes": len(model),
            "ravens_model_episode_s": ravens,
            "ravens_model_obs_s": float(np.sum([m["observations_s"] for m in model]) / n_obs),
            "ravens_model_obs_per_episode": float(n_obs / len(model)),
            "ravens_model_motion_s": float(np.mean([m["motion_s"] for m in model])),
            "ravens_model_sim_steps": float(np.mean([m["sim_steps"] for m in model])),
            "ravens_model_ik_calls": float(np.mean([m["ik_calls"] for m in model])),
            "ravens_model_success_rate": float(np.mean([m["total_reward"] > SUCCESS_THRESHOLD for m in model])),
            "our_episode_s_same_seeds": ours,
            "speedup_vs_ravens_model": ravens / ours if ours > 0 else float("inf"),
        })
        with_oracle = float(np.mean([m["episode_s"] + m["oracle_renders"] * m["oracle_render_s"] for m in model]))
        out.update({
            "ravens_model_oracle_renders": float(np.mean([m["oracle_renders"] for m in model])),
            "ravens_model_oracle_render_s": float(np.mean([m["oracle_render_s"] for m in model])),
            "ravens_model_episode_with_oracle_s": with_oracle,
            "speedup_vs_ravens_model_with_oracle": with_oracle / ours if ours > 0 else float("inf"),
        })
    out["wall_s"] = float(time.perf_counter() - wall0)
    out["seeds"] = seeds
    out["rewards"] = [float(r) for r in rewards]
    return out


def _world_of(env):
    return getattr(getattr(env, "unwrapped", env), "world", None)


# ---------------------------------------------------------------------------- Ravens model
def _quat_mul(a, b):
    import pybullet

    return pybullet.multiplyTransforms([0, 0, 0], a, [0, 0, 0], b)[1]


class RavensModel:
    """Ravens' observation and ``PickPlace`` schedule, emulated in an etn ``world`` with a robot
    (see the module docstring). Counts its simulation steps and IK calls."""

    def __init__(self, world):
        import pybullet

        self.pb = pybullet
        self.world, self.robot, self.cup = world, world.robot, world.effector
        self.cid = world.p._client
        self.joints = list(range(7))
        kin = self.robot.kin
        n_dof = kin.n_dof
        lower = list(kin.lower) + [0.0] * (n_dof - 7)
        upper = list(kin.upper) + [0.04] * (n_dof - 7)
        rest = list(self.robot._home_q) + [0.0] * (n_dof - 7)
        self.ik_args = dict(lowerLimits=lower, upperLimits=upper,
                            jointRanges=[u - lo for lo, u in zip(lower, upper)], restPoses=rest,
                            maxNumIterations=100, residualThreshold=1e-5, physicsClientId=self.cid)
        self.lower, self.upper = kin.lower, kin.upper
        self.ik_calls = 0
        self.steps = 0
        self._scenery: list[int] = []

    # -------------------------------------------------------------- observations
    def add_scenery(self) -> None:
        """Ravens' textured ground plane and grey workspace, as visual-only bodies (hidden from
        our own heightmap camera)."""
        pb, cid = self.pb, self.cid
        plane = pb.loadURDF("plane.urdf", [0, 0, -0.001], useFixedBase=True, physicsClientId=cid)
        for link in range(-1, pb.getNumJoints(plane, physicsClientId=cid)):
            pb.setCollisionFilterGroupMask(plane, link, 0, 0, physicsClientId=cid)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.25, 0.5, 0.0005],
                                   rgbaColor=[0.2, 0.2, 0.2, 1.0], physicsClientId=cid)
        workspace = pb.createMultiBody(0, -1, vis, [0.5, 0.0, 0.0], physicsClientId=cid)
        self._scenery = [plane, workspace]
        self.world.camera_hidden_ids.extend(self._scenery)

    def _matrices(self, position, euler, focal: float, zrange):
        """Ravens' view and projection matrices of a camera at ``position`` (m) with Euler
        angles ``euler`` (its z axis looks, its -y axis is up), focal length ``focal`` (px)."""
        pb = self.pb
        height, width = RAVENS_IMAGE_SIZE
        rotm = np.float32(pb.getMatrixFromQuaternion(pb.getQuaternionFromEuler(euler))).reshape(3, 3)
        lookdir = (rotm @ np.float32([0, 0, 1]).reshape(3, 1)).reshape(-1)
        updir = (rotm @ np.float32([0, -1, 0]).reshape(3, 1)).reshape(-1)
        position = np.asarray(position)
        viewm = pb.computeViewMatrix(position, position + lookdir, updir)
        fovh = 180 * np.arctan((height / 2) / focal) * 2 / np.pi
        projm = pb.computeProjectionMatrixFOV(fovh, width / height, zrange[0], zrange[1])
        return viewm, projm

    def render_camera(self, position, euler):
        """One of Ravens' ``render_camera`` calls: colour (H, W, 3) uint8, depth (H, W) m, segmentation."""
        pb, cid = self.pb, self.cid
        (height, width), (znear, zfar) = RAVENS_IMAGE_SIZE, RAVENS_ZRANGE
        viewm, projm = self._matrices(position, euler, RAVENS_FOCAL, RAVENS_ZRANGE)
        _, _, color, depth, segm = pb.getCameraImage(
            width=width, height=height, viewMatrix=viewm, projectionMatrix=projm, shadow=1,
            flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, renderer=pb.ER_TINY_RENDERER,
            physicsClientId=cid)
        color = np.array(color, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]
        zbuffer = np.array(depth).reshape(height, width)
        depth = (zfar + znear - (2.0 * zbuffer - 1.0) * (zfar - znear))
        depth = (2.0 * znear * zfar) / depth
        segm = np.uint8(segm).reshape(height, width)
        return color, depth, segm

    def render_oracle(self) -> float:
        """Seconds of one render of Ravens' oracle camera (``get_true_image``)."""
        pb, cid = self.pb, self.cid
        height, width = RAVENS_IMAGE_SIZE
        t0 = time.perf_counter()
        viewm, projm = self._matrices(RAVENS_ORACLE[0], RAVENS_ORACLE[1], RAVENS_ORACLE_FOCAL, RAVENS_ORACLE_ZRANGE)
        _, _, color, depth, segm = pb.getCameraImage(
            width=width, height=height, viewMatrix=viewm, projectionMatrix=projm, shadow=1,
            flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, renderer=pb.ER_TINY_RENDERER,
            physicsClientId=cid)
        np.array(color, dtype=np.uint8).reshape(height, width, 4)
        np.array(depth).reshape(height, width)
        np.uint8(segm).reshape(height, width)
        return time.perf_counter() - t0

    def observe(self) -> float:
        """Seconds taken by one Ravens observation (three cameras)."""
        t0 = time.perf_counter()
        obs = {"color": (), "depth": ()}
        for position, euler in RAVENS_CAMERAS:
            color, depth, _ = self.render_camera(position, euler)
            obs["color"] += (color,)
            obs["depth"] += (depth,)
        return time.perf_counter() - t0

    # -------------------------------------------------------------------- motion
    def movej(self, targj, speed: float = RAVENS_SPEED) -> bool:
        """Ravens' ``movej``; returns True on a timeout."""
        pb, cid, body = self.pb, self.cid, self.robot.body
        gains = np.ones(len(self.joints))
        for _ in range(RAVENS_MOVEJ_STEPS):
            currj = np.array([pb.getJointState(body, i, physicsClientId=cid)[0] for i in self.joints])
            diffj = targj - currj
            if all(np.abs(diffj) < 1e-2):
                return False
            norm = np.linalg.norm(diffj)
            v = diffj / norm if norm > 0 else 0
            stepj = currj + v * speed
            pb.setJointMotorControlArray(bodyIndex=body, jointIndices=self.joints,
                                         controlMode=pb.POSITION_CONTROL, targetPositions=stepj,
                                         positionGains=gains, physicsClientId=cid)
            pb.stepSimulation(physicsClientId=cid)
            self.steps += 1
            self.world.steps += 1
        return True

    def solve_ik(self, pose) -> np.ndarray:
        """Ravens' ``solve_ik`` on our arm (the hand link, PyBullet's IK); joints clipped to the
        Panda's limits (Ravens wraps the UR5's unlimited joints instead)."""
        self.ik_calls += 1
        joints = self.pb.calculateInverseKinematics(self.robot.body, self._link, pose[0], pose[1],
                                                    **self.ik_args)
        return np.clip(np.float32(joints[:7]), self.lower, self.upper)

    _link = 8  # the Panda's hand (etn.sim.robot.HAND_LINK)

    def movep(self, pose, speed: float = RAVENS_SPEED) -> bool:
        return self.movej(self.solve_ik(pose), speed)

    def tool_pose(self, tip, yaw: float):
        """The hand pose (position, quaternion) putting the tool tip at ``tip`` pointing down."""
        pos, _ = self.robot.hand_target(tip, yaw)
        quat = _quat_mul(self.pb.getQuaternionFromEuler((0.0, 0.0, yaw)),
                         self.pb.getQuaternionFromEuler((math.pi, 0.0, 0.0)))
        return pos.tolist(), quat

    def pick_place(self, pick, place, height: float = RAVENS_HEIGHT, speed: float = RAVENS_SPEED) -> bool:
        """Ravens' ``PickPlace(height, speed).__call__`` with picks/places (x, y, theta); True on a
        timeout. As in Ravens, ``height`` and ``speed`` set the lift after the grasp and the
        carry and descent to the place; the approach and the retreats keep 0.32 m and 0.01."""

        world, cup = self.world, self.cup
        (px, py, pt), (qx, qy, qt) = pick, place
        pick_yaw, place_yaw = moves.hand_yaws(self.robot, (px, py), pt, (qx, qy), qt)
        # Ravens' pick pose is at the height the heightmap reads there (the top surface).
        top = float(moves.surfaces(world, moves.disc((px, py), cup.RADIUS), top=1.0).max())
        prepick = np.array([px, py, top + 0.32])
        timeout = self.movep(self.tool_pose(prepick, pick_yaw))
        target = prepick.copy()
        for _ in range(RAVENS_MAX_DESCENT):
            if cup.detect_contact():
                break
            target[2] -= RAVENS_DELTA
            timeout |= self.movep(self.tool_pose(target, pick_yaw))
            if timeout:
                return True
        cup.activate()
        postpick = np.array([px, py, top + height])
        timeout |= self.movep(self.tool_pose(postpick, pick_yaw), speed)
        if cup.check_grasp():
            lo, _ = world.p.getAABB(cup.held_id)
            tip, _, _ = self.robot.tip_pose()
            hang = max(0.0, float(tip[2] - lo[2]))
            below = float(moves.surfaces(world, moves.disc((qx, qy), 0.005), top=1.0).max())
            place_z = below + hang / 2  # Ravens' place pose: the object's centre on its target
            target = np.array([qx, qy, place_z + height])
            for _ in range(RAVENS_MAX_DESCENT):
                if cup.detect_contact():
                    break
                target[2] -= RAVENS_DELTA
                timeout |= self.movep(self.tool_pose(target, place_yaw), speed)
                if timeout:
                    return True
            cup.release()
            timeout |= self.movep(self.tool_pose((qx, qy, place_z + 0.32), place_yaw))
        else:
            cup.release()
            timeout |= self.movep(self.tool_pose(prepick, pick_yaw))
        return bool(timeout)

    def push(self, pick, place) -> bool:
        """Ravens' ``primitives.push`` with the spatula; True on a timeout.

        The blade's start, end and yaw are those of our push (``etn.sim.push``: the same
        2 cm / 5 cm adjustments, the same blade height), so the modelled episode pushes
        the cubes as ours does; the schedule is Ravens': ``movep`` to 0.31 m above the
        start, ``movep`` down to it, one ``movep`` at speed 0.003 per 1 cm of the push
        and one to its end, then ``movep`` to 0.31 m above the end."""

        pos0, pos1, u = our_push.push_line(pick[:2], place[:2])
        if u is None:
            return False
        yaw = our_push.hand_yaw(self.robot, pos0, pos1, u)
        z = our_push.PUSH_Z
        timeout = self.movep(self.tool_pose((pos0[0], pos0[1], RAVENS_PUSH_HEIGHT), yaw))
        timeout |= self.movep(self.tool_pose((pos0[0], pos0[1], z), yaw))
        n_push = int(np.floor(np.linalg.norm(pos1 - pos0) / RAVENS_PUSH_STEP))
        for k in range(n_push):
            if timeout:
                return True
            target = pos0 + u * (k + 1) * RAVENS_PUSH_STEP
            timeout |= self.movep(self.tool_pose((target[0], target[1], z), yaw), speed=RAVENS_PUSH_SPEED)
        timeout |= self.movep(self.tool_pose((pos1[0], pos1[1], z), yaw), speed=RAVENS_PUSH_SPEED)
        timeout |= self.movep(self.tool_pose((pos1[0], pos1[1], RAVENS_PUSH_HEIGHT), yaw))
        return bool(timeout)

    def settle(self, max_steps: int = 10 * RAVENS_MOVEJ_STEPS) -> None:
        """Ravens' ``while not self.is_static: p.stepSimulation()`` (bounded here)."""
        before = self.world.steps
        self.world.settle(max_steps=max_steps)
        self.steps += self.world.steps - before


def ravens_model_episode(env, seed: int, max_actions: int | None = None) -> dict:
    """One modelled Ravens episode of ``env``'s task on ``seed`` (see the module docstring).

    The scene is ``env.reset(seed)``'s (not timed: Ravens' reset is not modelled); the
    oracle (not timed) picks the actions, at most ``max_actions`` of them (``run`` passes
    the number our episode took, so that an episode the model's motion fails -- as the
    rope's does -- is not charged more actions than ours). The physics runs with Ravens'
    settings (PyBullet's default 50 solver iterations and 2 cm contact-breaking threshold)
    whatever the task and our world declare.
    Returns ``episode_s`` (observations + motion), ``observations``, ``observations_s``,
    ``motion_s``, ``sim_steps``, ``ik_calls``, ``actions``, ``total_reward``, and apart
    ``oracle_renders`` (how many the scene and the actions cost Ravens) and
    ``oracle_render_s`` (one of them, timed).
    """
    inner = getattr(env, "unwrapped", env)
    inner.reset(seed=int(seed))
    world, task = inner.world, inner.task
    world.p.setPhysicsEngineParameter(numSolverIterations=RAVENS_SOLVER_ITERATIONS,
                                      contactBreakingThreshold=RAVENS_CONTACT_THRESHOLD)
    try:
        return _model_episode(inner, world, task, max_actions)
    finally:  # the world's own settings again (the threshold is process-wide: our episodes')
        world.apply_physics()


def _model_episode(inner, world, task, max_actions) -> dict:
    from etn.env import parse_action

    scene_bodies = len(world.rigid_ids) + len(world.fixed_ids) + len(world.deformable_ids)
    model = RavensModel(world)
    model.add_scenery()
    oracle_s = model.render_oracle()
    obs_s = [model.observe()]  # reset() ends with step(): one observation
    motion_s, total, actions = 0.0, 0.0, 0
    limit = int(task.max_steps) if max_actions is None else min(int(task.max_steps), int(max_actions))
    for _ in range(limit):
        action = inner.oracle_action()
        if action is None:
            break
        pick, place = parse_action(action)
        t0 = time.perf_counter()
        if task.primitive is our_push.push:
            timeout = model.push(pick, place)
        else:
            timeout = model.pick_place(pick, place, *RAVENS_PICK_PLACE_ARGS.get(task.primitive, ()))
        if not timeout:
            model.settle()
        motion_s += time.perf_counter() - t0
        actions += 1
        obs_s.append(model.observe())
        if timeout:
            break
        reward, _ = task.reward(world)
        total += reward
        if task.after_step(world):  # as EtnEnv.step: the task changed the scene (a new box)
            t0 = time.perf_counter()
            model.settle()
            motion_s += time.perf_counter() - t0
        if task.done():
            break
    return {"episode_s": float(sum(obs_s) + motion_s), "observations": len(obs_s),
            "observations_s": float(sum(obs_s)), "motion_s": float(motion_s), "sim_steps": model.steps,
            "ik_calls": model.ik_calls, "actions": actions, "total_reward": float(total),
            "oracle_renders": scene_bodies + actions, "oracle_render_s": float(oracle_s)}


def print_result(result: dict, console=None) -> None:
    """Print ``run``'s result as a rich table."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    seeds = result.get("seeds") or []
    seed_text = f"{seeds[0]}..{seeds[-1]} step {seeds[1] - seeds[0]}" if len(seeds) > 1 else str(seeds)
    table = Table(title=f"oracle on {result['task']}", caption=f"{result['episodes']} episodes, seeds {seed_text}")
    table.add_column("metric")
    table.add_column("value", justify="right")
    rows = [
        ("episodes / s", f"{result['episodes_per_s']:.3g}"),
        ("seconds / episode (reset + steps)", f"{result['mean_episode_s']:.3g}"),
        ("seconds / reset", f"{result['mean_reset_s']:.3g}"),
        ("seconds / step (oracle included)", f"{result['mean_step_s']:.3g}"),
        ("mean steps", f"{result['mean_steps']:.3g}"),
        ("mean oracle reward", f"{result['mean_reward']:.3f}"),
        ("success rate (reward > 0.99)", f"{result['success_rate']:.1%}"),
        ("environment start-up (s)", f"{result['env_init_s']:.3g}"),
    ]
    if "mean_sim_steps" in result:
        rows.append(("simulation steps / episode", f"{result['mean_sim_steps']:.0f}"))
    if "ravens_model_episode_s" in result:
        n = result["ravens_model_episodes"]
        rows += [
            (f"Ravens MODEL: seconds / episode ({n} seeds)", f"{result['ravens_model_episode_s']:.3g}"),
            ("  model: observations / episode x s each",
             f"{result['ravens_model_obs_per_episode']:.2g} x {result['ravens_model_obs_s']:.3g}"),
            ("  model: emulated motion s / episode", f"{result['ravens_model_motion_s']:.3g}"),
            ("  model: simulation steps / IK calls per episode",
             f"{result['ravens_model_sim_steps']:.0f} / {result['ravens_model_ik_calls']:.0f}"),
            ("  model: oracle success rate", f"{result['ravens_model_success_rate']:.1%}"),
            ("ours on the same seeds: seconds / episode", f"{result['our_episode_s_same_seeds']:.3g}"),
            ("speed-up vs the Ravens MODEL", f"{result['speedup_vs_ravens_model']:.3g}x"),
            ("  model + oracle renders: renders x s each",
             f"{result['ravens_model_oracle_renders']:.3g} x {result['ravens_model_oracle_render_s']:.3g}"),
            ("  model + oracle renders: seconds / episode", f"{result['ravens_model_episode_with_oracle_s']:.3g}"),
            ("  speed-up vs the MODEL + oracle renders", f"{result['speedup_vs_ravens_model_with_oracle']:.3g}x"),
        ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
    if "ravens_model_episode_s" in result:
        console.print("The Ravens numbers are a cost model (Ravens' observations and motion schedule "
                      "emulated here, see etn.bench.sim), not a measurement of Google's code.")
