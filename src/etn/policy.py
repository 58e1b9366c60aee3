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
from etn.checkpoint import CheckpointError, latest_valid_checkpoint, list_checkpoints, load_checkpoint, read_metadata
from etn.config import TrainConfig, resolve_device
from etn.io import warn
from etn.run import best_step
from etn.models.preprocess import preprocess


#: Plausible heights (metres above the table): a little below it (sensor noise, a table
#: that is not quite flat) up to the top of the workspace bounds plus this margin.
MIN_HEIGHT = -0.01
HEIGHT_MARGIN = 0.05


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
    ps = _pixel_size(obs["pixel_size"])
    if not np.isclose(ps, pixel_size, rtol=1e-4):
        raise ValueError(f"observation pixel_size {ps} does not match the policy's {pixel_size}")
    b = _bounds(obs["bounds"])
    if not np.allclose(b[:2], np.asarray(bounds)[:2], atol=1e-6):
        raise ValueError(f"observation bounds {b.tolist()} do not match the policy's {np.asarray(bounds).tolist()}")
    _check_heights(depth, float(np.asarray(bounds)[2, 1]))  # the policy's workspace, not the caller's claim


def _pixel_size(value) -> float:
    try:
        if value is None or isinstance(value, (str, bytes)) or np.ndim(value) != 0:
            raise TypeError
        ps = float(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError):
        raise ValueError(f"observation pixel_size must be a number (metres per cell), got {value!r}") from None
    if not np.isfinite(ps) or ps <= 0:
        raise ValueError(f"observation pixel_size must be a positive number of metres, got {ps}")
    return ps


def _bounds(value) -> np.ndarray:
    try:
        if value is None or isinstance(value, (str, bytes)):
            raise TypeError
        b = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"observation bounds must be a (3, 2) array of numbers, got {value!r}") from None
    if b.shape != (3, 2):
        raise ValueError(f"observation bounds must have shape (3, 2) ([[x0, x1], [y0, y1], [z0, z1]]), got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError(f"observation bounds must be finite, got {b.tolist()}")
    if not np.all(b[:, 0] < b[:, 1]):
        raise ValueError(f"observation bounds need min < max in every row, got {b.tolist()}")
    return b


def _check_heights(depth: np.ndarray, z_max: float) -> None:
    lo, hi = float(depth.min()), float(depth.max())
    top = z_max + HEIGHT_MARGIN
    if lo >= MIN_HEIGHT and hi <= top:
        return
    if hi > top:
        if float(np.median(depth)) > top:
            hint = "most cells are far above the table: heights must be measured from the table top, " \
                   "not distances from the camera or the floor"
        elif hi <= 1000 * top and lo >= 1000 * MIN_HEIGHT:
            hint = "they look like millimetres: divide by 1000"
        else:
            hint = "some cells are far above the workspace: check the camera calibration"
        raise ValueError(f"observation 'depth' reaches {hi:.4g} m, above the workspace top {top:.3g} m; {hint}")
    if float(np.median(depth)) < MIN_HEIGHT or abs(lo) > abs(hi):
        hint = "they look negated: heights are positive upwards from the table top"
    else:
        hint = "subtract the table's height, so that the table reads 0"
    raise ValueError(f"observation 'depth' goes down to {lo:.4g} m, below the table ({MIN_HEIGHT} m); {hint}")


class Policy:
    """A trained agent wrapped for deployment: ``act(obs) -> {"pick": (x, y, theta), "place": ...}``."""

    def __init__(self, agent, coder, config: TrainConfig | None = None, device: str = "cpu", step: int | None = None):
        self.agent = agent.to(device).eval()
        self.coder = coder
        self.config = config
        self.device = device
        self.step = step

    def plan(self, obs: dict) -> dict:
        """Like ``act`` but also returns pixel labels and the logit maps (for drawing)."""
        validate_observation(obs, self.coder.pixel_size, bounds=self.coder.bounds)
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
        _, newest, skipped = latest_valid_checkpoint(path)
        for bad, reason in skipped:
            warn(f"skipped checkpoint {bad.name}: {reason}; using {newest.name}")
        return newest
    if which == "best":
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
