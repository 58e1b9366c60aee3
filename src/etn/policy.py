"""The deployment API: observation dict -> pick and place poses in world coordinates.

``load_policy(path)`` rebuilds a trained agent from a run folder (or one
checkpoint file) without importing the simulator, so a real robot can call
``policy.act(obs)`` with heightmaps made from its own depth camera.

What ``obs`` must hold depends on what the agent reads (``BaseAgent.inputs``): the heightmap
(``color``, ``depth``, ``pixel_size``, ``bounds``; ``validate_observation``), plus the goal image
``obs["goal"]`` for goal-conditioned agents (``validate_goal``), or, for the GT-state agents,
only the ground-truth state ``obs["state"]`` (``etn.state``; ``validate_state``), which the
evaluation loop takes from the environment's ``info["state"]``.
"""

from __future__ import annotations

import json
import operator
from pathlib import Path

import numpy as np
import torch

from etn import geometry
from etn import state as gt_state
from etn.agents.registry import build_agent
from etn.checkpoint import CheckpointError, latest_valid_checkpoint, list_checkpoints, load_checkpoint, read_metadata
from etn.config import TrainConfig, resolve_device
from etn.io import warn
from etn.precision import check_precision
from etn.run import best_step


#: Plausible heights: owned by ``etn.geometry`` (kept here by name for callers of this module).
MIN_HEIGHT = geometry.MIN_HEIGHT
HEIGHT_MARGIN = geometry.HEIGHT_MARGIN


def validate_observation(obs, pixel_size: float = geometry.PIXEL_SIZE, shape=geometry.HEIGHTMAP_SHAPE,
                         bounds=geometry.BOUNDS) -> None:
    """Raise ValueError naming the problem if ``obs`` is not a valid heightmap observation.

    Required keys: ``color`` uint8 (H, W, 3); ``depth`` float (H, W), heights above the
    table in metres, each in [MIN_HEIGHT, the policy's z-max + HEIGHT_MARGIN]; ``pixel_size``
    (metres per cell) and ``bounds`` ((3, 2) finite, min < max per row), both equal to the
    policy's. Implausible heights get a hint at the usual mistake (millimetres, a flipped
    sign, heights measured from the camera or the floor instead of the table).
    """
    if not isinstance(obs, dict):
        raise ValueError(f"observation must be a dict with 'color' and 'depth', got {type(obs).__name__}")
    for key in ("color", "depth", "pixel_size", "bounds"):
        if key not in obs:
            raise ValueError(f"observation is missing {key!r}")
    color, depth = np.asarray(obs["color"]), np.asarray(obs["depth"])
    h, w = shape
    if color.shape != (h, w, 3):
        raise ValueError(f"observation 'color' must have shape {(h, w, 3)}, got {color.shape}")
    if color.dtype != np.uint8:
        raise ValueError(f"observation 'color' must be uint8, got {color.dtype}")
    if depth.shape != (h, w):
        raise ValueError(f"observation 'depth' must have shape {(h, w)}, got {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"observation 'depth' must be float heights in metres, got {depth.dtype}")
    if not np.all(np.isfinite(depth)):
        raise ValueError(f"observation 'depth' has {int(np.sum(~np.isfinite(depth)))} NaN or infinite values")
    ps = geometry.as_pixel_size(obs["pixel_size"], "observation pixel_size")
    if not np.isclose(ps, pixel_size, rtol=1e-4):
        raise ValueError(f"observation pixel_size {ps} does not match the policy's {pixel_size}")
    b = geometry.as_bounds(obs["bounds"], "observation bounds")
    if not np.allclose(b[:2], np.asarray(bounds)[:2], atol=1e-6):
        raise ValueError(f"observation bounds {b.tolist()} do not match the policy's {np.asarray(bounds).tolist()}")
    # the policy's workspace, not the caller's claim
    geometry.check_heights(depth, float(np.asarray(bounds)[2, 1]), "observation 'depth'")


def validate_goal(obs, bounds=geometry.BOUNDS) -> dict:
    """The goal image ``obs["goal"] = {"color", "depth"}`` of a goal-conditioned observation,
    checked as the scene is (same shapes, dtypes and plausible heights); ValueError otherwise."""
    goal = obs.get("goal") if isinstance(obs, dict) else None
    if not isinstance(goal, dict) or "color" not in goal or "depth" not in goal:
        raise ValueError("this policy is goal-conditioned: the observation needs obs['goal'] = "
                         "{'color': uint8 (H, W, 3), 'depth': float32 (H, W)}, the goal image")
    try:
        validate_observation({**goal, "pixel_size": obs["pixel_size"], "bounds": obs["bounds"]},
                             float(obs["pixel_size"]), shape=np.shape(obs["depth"]), bounds=bounds)
    except ValueError as err:
        raise ValueError(f"goal image: {err}") from None
    return goal


def validate_state(obs, n_slots: int) -> np.ndarray:
    """The ground-truth state ``obs["state"]`` (``etn.state``: float32 (n_slots, 8)) of a GT-state
    policy's observation, checked; ValueError naming the problem otherwise."""
    if not isinstance(obs, dict) or "state" not in obs:
        raise ValueError(f"this policy sees the ground-truth state, not images: the observation needs "
                         f"obs['state'], a ({n_slots}, {gt_state.N_FEATURES}) array ({', '.join(gt_state.FEATURES)}; "
                         "etn.state), as the environment reports it in info['state']")
    return gt_state.check_state(obs["state"], n_slots, "observation 'state'")


class Policy:
    """A trained agent wrapped for deployment: ``act(obs) -> {"pick": (x, y, theta), "place": ...}``."""

    def __init__(self, agent, coder, config: TrainConfig | None = None, device: str = "cpu", step: int | None = None):
        self.agent = agent.to(device).eval()
        self.coder = coder
        self.config = config
        self.device = device
        self.step = step

    def plan(self, obs: dict) -> dict:
        """Like ``act`` but also returns pixel labels and the agent's maps (``BaseAgent.plan``)."""
        if self.agent.inputs == "state":  # images, if given, are ignored
            obs = {"state": validate_state(obs, self.agent.n_slots)}
        else:
            validate_observation(obs, self.coder.pixel_size, bounds=self.coder.bounds)
            if self.agent.goal_conditioned:
                validate_goal(obs, self.coder.bounds)
            # a goal image given to a policy trained without goals is ignored, and so is a state
        x = self.agent.observation_input(obs, self.device)
        with self.agent.autocast():  # the agent's precision (etn.precision)
            return self.agent.plan(x, self.coder)

    def act(self, obs: dict) -> dict:
        """Pick and place poses (x, y, theta) in world metres and radians."""
        return self.plan(obs)["action"]


def resolve_checkpoint(path: str | Path, which: str | int = "last") -> Path:
    """The checkpoint file that ``which`` names in run folder ``path``; a file is returned as is.

    ``which`` is one of

    * ``"last"``: the newest checkpoint that verifies (``checkpoint.latest_valid_checkpoint``);
      newer ones that do not are skipped with a warning naming each and why;
    * ``"best"``: the checkpoint at the step of the run's best periodic evaluation on
      validation seeds (``run.best_step``; ties: the earliest). A run trained without
      ``--eval-every`` has no such curve, and a best step without a checkpoint cannot be
      loaded: both are ``CheckpointError`` (there is no silent fallback to another step);
    * a step number (``int``, or a ``str`` of digits): that step's checkpoint.

    Raises:
        CheckpointError: no such folder or file, no checkpoints, no evaluations for
            ``"best"``, no checkpoint at the requested step, or an unknown ``which``.
    """
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise CheckpointError(f"no run folder or checkpoint at {path}")
    ckpts = dict(list_checkpoints(path))
    if not ckpts:
        raise CheckpointError(f"{path} holds no checkpoints")
    if which == "last":
        _, newest, skipped = latest_valid_checkpoint(path)
        for bad, reason in skipped:
            warn(f"skipped checkpoint {bad.name}: {reason}; using {newest.name}")
        return newest
    if which == "best":
        step = best_step(path)
        if step is None:
            raise CheckpointError(f"{path} has no validation evaluations to pick the best checkpoint from "
                                  f"(train with --eval-every K); use checkpoint 'last' or a step number")
        if step not in ckpts:
            raise CheckpointError(f"{path}: the best validation step {step} has no checkpoint "
                                  f"(it has {sorted(ckpts)}); use 'last' or one of those steps")
        return ckpts[step]
    try:
        if isinstance(which, bool):
            raise TypeError
        step = int(which) if isinstance(which, str) else operator.index(which)
    except (TypeError, ValueError):
        raise CheckpointError(f"checkpoint must be 'last', 'best' or a step number, got {which!r}") from None
    if step not in ckpts:
        raise CheckpointError(f"{path} has no checkpoint at step {step}; it has {sorted(ckpts)}")
    return ckpts[step]


def load_agent(path: str | Path, which: str | int = "last", device: str = "auto"):
    """(agent, coder, config, step) from a run folder or checkpoint file (``which``: see ``resolve_checkpoint``)."""
    ckpt = resolve_checkpoint(path, which)
    config = TrainConfig.from_dict(json.loads(read_metadata(ckpt)["config"]))
    agent, coder = build_agent(config)
    meta = load_checkpoint(ckpt, agent)
    return agent.to(resolve_device(device)), coder, config, meta["step"]


def load_policy(path: str | Path, device: str = "auto", checkpoint: str | int = "last",
                precision: str | None = None) -> Policy:
    """Load a trained policy from a run folder or a checkpoint file (no simulator import).

    Args:
        path: a run folder (``etn train --out``) or one checkpoint file (``checkpoint`` is then ignored).
        device: ``"auto"`` (CUDA if available), ``"cpu"`` or ``"cuda"``.
        checkpoint: ``"last"`` (default: the newest checkpoint that verifies), ``"best"`` (the
            step of the best validation evaluation; an error for a run without ``--eval-every``)
            or a step number; see :func:`resolve_checkpoint`. ``Policy.step`` says which was loaded.
        precision: the networks' arithmetic (``etn.precision.PRECISIONS``); None: the run's
            (``TrainConfig.precision``, "fp32" for runs saved before it existed).
    """
    device = resolve_device(device)
    agent, coder, config, step = load_agent(path, checkpoint, device)
    if precision is not None:
        agent.precision = check_precision(precision, device)
    return Policy(agent, coder, config, device=device, step=step)
