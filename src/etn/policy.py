"""The deployment API: observation dict -> pick and place poses in world coordinates.

``load_policy(path)`` rebuilds a trained agent from a run folder (or one
checkpoint file) without importing the simulator, so a real robot can call
``policy.act(obs)`` with heightmaps made from its own depth camera.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from etn import geometry
from etn.agents.registry import build_agent
from etn.checkpoint import CheckpointError, list_checkpoints, load_checkpoint, read_metadata
from etn.config import TrainConfig, resolve_device
from etn.models.preprocess import preprocess


def validate_observation(obs, pixel_size: float = geometry.PIXEL_SIZE, shape=geometry.HEIGHTMAP_SHAPE) -> None:
    """Raise ValueError naming the problem if ``obs`` is not a valid heightmap observation."""
    if not isinstance(obs, dict):
        raise ValueError(f"observation must be a dict with 'color' and 'depth', got {type(obs).__name__}")
    for key in ("color", "depth"):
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
    if "pixel_size" in obs:
        ps = float(np.asarray(obs["pixel_size"]))
        if not np.isclose(ps, pixel_size, rtol=1e-4):
            raise ValueError(f"observation pixel_size {ps} does not match the policy's {pixel_size}")
    if "bounds" in obs:
        b = np.asarray(obs["bounds"], dtype=np.float64)
        if b.shape != (3, 2) or not np.allclose(b[:2], geometry.BOUNDS[:2], atol=1e-6):
            raise ValueError(f"observation bounds {b.tolist()} do not match the policy's {geometry.BOUNDS.tolist()}")


class Policy:
    """A trained agent wrapped for deployment: ``act(obs) -> {"pick": (x, y, theta), "place": ...}``."""

    def __init__(self, agent, coder, config: TrainConfig, device: str = "cpu", step: int | None = None):
        self.agent = agent.to(device).eval()
        self.coder = coder
        self.config = config
        self.device = device
        self.step = step

    def plan(self, obs: dict) -> dict:
        """Like ``act`` but also returns pixel labels and the logit maps (for drawing)."""
        validate_observation(obs, self.coder.pixel_size)
        x = preprocess(np.asarray(obs["color"]), np.asarray(obs["depth"], dtype=np.float32)).to(self.device)
        out = self.agent.act(x)
        out["action"] = self.coder.decode(out["pick_uv"], out["pick_bin"], out["place_uv"], out["place_bin"])
        return out

    def act(self, obs: dict) -> dict:
        """Pick and place poses (x, y, theta) in world metres and radians."""
        return self.plan(obs)["action"]


def resolve_checkpoint(path: str | Path, which: str = "last") -> Path:
    """A run folder + 'last' | 'best' | STEP -> checkpoint file; a file is returned as is."""
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise CheckpointError(f"no run folder or checkpoint at {path}")
    ckpts = dict(list_checkpoints(path))
    if not ckpts:
        raise CheckpointError(f"{path} holds no checkpoints")
    if which == "last":
        return ckpts[max(ckpts)]
    if which == "best":
        from etn.evaluate import best_step

        step = best_step(path)
        if step is None or step not in ckpts:
            return ckpts[max(ckpts)]
        return ckpts[step]
    try:
        step = int(which)
    except ValueError:
        raise CheckpointError(f"checkpoint must be last, best or a step number, got {which!r}") from None
    if step not in ckpts:
        raise CheckpointError(f"{path} has no checkpoint at step {step}; it has {sorted(ckpts)}")
    return ckpts[step]


def load_agent(path: str | Path, which: str = "last", device: str = "auto"):
    """(agent, coder, config, step) from a run folder or checkpoint file."""
    ckpt = resolve_checkpoint(path, which)
    config = TrainConfig.from_dict(json.loads(read_metadata(ckpt)["config"]))
    agent, coder = build_agent(config)
    meta = load_checkpoint(ckpt, agent)
    return agent.to(resolve_device(device)), coder, config, meta["step"]


def load_policy(path: str | Path, device: str = "auto", checkpoint: str = "last") -> Policy:
    """Load a trained policy from a run folder (its last checkpoint by default) or a checkpoint file."""
    device = resolve_device(device)
    agent, coder, config, step = load_agent(path, checkpoint, device)
    return Policy(agent, coder, config, device=device, step=step)
