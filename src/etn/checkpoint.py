"""Checkpoints: learnable parameters, optimiser state and RNG state in one safetensors file.

A checkpoint ``ckpt-0001000.safetensors`` holds

* ``model/<name>``: the model's learnable parameters and persistent buffers
  (not e2cnn's expanded filters, which are rebuilt from the parameters);
* ``optim/<i>/<key>``: Adam's per-parameter state, in parameter order;
* ``rng/torch``: torch's CPU generator state;

and, in the header metadata, the step, the training config, the optimiser's
hyper-parameters, the numpy generator state as JSON and ``sha256``, a digest of
every tensor (name, dtype, shape and bytes; see ``tensor_digest``). Writes are
atomic (temporary file, fsync, rename), so a killed run never leaves a partial file.

Reading verifies: the header and format, the digest (a flipped byte anywhere in the
tensor data is a ``CheckpointError``), and that every model parameter is finite.
Checkpoints written before the digest existed load without that check.
``latest_valid_checkpoint`` finds the newest checkpoint of a run that passes all of it.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from etn.io import atomic_target

CKPT_PATTERN = re.compile(r"^ckpt-(\d{7})\.safetensors$")


class CheckpointError(ValueError):
    """A checkpoint file is missing, corrupt or does not match the model."""


def checkpoint_name(step: int) -> str:
    return f"ckpt-{step:07d}.safetensors"


def list_checkpoints(run_dir: str | Path) -> list[tuple[int, Path]]:
    """(step, path) of every checkpoint in ``run_dir``, by step."""
    run_dir = Path(run_dir)
    found = []
    if run_dir.is_dir():
        for p in run_dir.iterdir():
            m = CKPT_PATTERN.match(p.name)
            if m:
                found.append((int(m.group(1)), p))
    return sorted(found)


def learnable_state(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    """Parameters and persistent buffers, contiguous and detached, on the CPU.

    Models may define ``learnable_state_dict()`` to leave out derived tensors
    (e2cnn's expanded filters and bases).
    """
    state = model.learnable_state_dict() if hasattr(model, "learnable_state_dict") else model.state_dict()
    return {k: v.detach().to("cpu").contiguous() for k, v in state.items()}


def tensor_digest(tensors: dict[str, torch.Tensor]) -> str:
    """SHA-256 (hex) of tensors: for each name in sorted order, the name, dtype, shape and raw bytes."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].detach().to("cpu").contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def save_checkpoint(
    path: str | Path,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None,
    step: int,
    config: dict,
    rng: np.random.Generator | None = None,
    extra: dict | None = None,
) -> Path:
    path = Path(path)
    tensors = {f"model/{k}": v for k, v in learnable_state(model).items()}
    meta = {"step": str(step), "config": json.dumps(config), "format": "etn-checkpoint-1"}
    if optimizer is not None:
        opt = optimizer.state_dict()
        meta["optim_groups"] = json.dumps(opt["param_groups"])
        for i, st in opt["state"].items():
            for key, value in st.items():
                tensors[f"optim/{i}/{key}"] = torch.as_tensor(value).detach().to("cpu").contiguous()
    tensors["rng/torch"] = torch.get_rng_state()
    if rng is not None:
        meta["rng_numpy"] = json.dumps(rng.bit_generator.state)
    if extra:
        meta["extra"] = json.dumps(extra)
    meta["sha256"] = tensor_digest(tensors)
    with atomic_target(path) as tmp:
        save_file(tensors, tmp, metadata=meta)
    return path


def read_metadata(path: str | Path) -> dict:
    """The header metadata of a checkpoint (no tensors are read)."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
    except (SafetensorError, OSError, ValueError) as err:
        raise CheckpointError(f"{path} is not a readable checkpoint: {err}") from err
    if meta.get("format") != "etn-checkpoint-1":
        raise CheckpointError(f"{path} is not an etn checkpoint (format={meta.get('format')!r})")
    return meta


def read_checkpoint(path: str | Path) -> tuple[dict[str, torch.Tensor], dict]:
    """(tensors, metadata) of a checkpoint, or CheckpointError naming the file."""
    meta = read_metadata(path)  # checks the file and its format first
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as err:
        raise CheckpointError(f"{path} is not a readable checkpoint: {err}") from err
    if "sha256" in meta and tensor_digest(tensors) != meta["sha256"]:
        raise CheckpointError(f"{path} is corrupt: its tensors do not match the checksum stored with them")
    bad = [k for k, v in tensors.items() if k.startswith("model/") and v.is_floating_point()
           and not bool(torch.isfinite(v).all())]
    if bad:
        raise CheckpointError(f"{path} has non-finite (NaN or infinite) parameters: {', '.join(bad[:3])}"
                              + (f" and {len(bad) - 3} more" if len(bad) > 3 else ""))
    return tensors, meta


def latest_valid_checkpoint(run_dir: str | Path) -> tuple[int, Path, list[tuple[Path, str]]] | None:
    """(step, path, skipped) of the newest checkpoint of ``run_dir`` that reads and verifies.

    ``skipped`` lists the newer checkpoints that did not, each with the reason. None when the
    folder has no checkpoint; ``CheckpointError`` when it has some and none is valid.
    """
    skipped: list[tuple[Path, str]] = []
    for step, path in reversed(list_checkpoints(run_dir)):
        try:
            meta = read_checkpoint(path)[1]
        except CheckpointError as err:
            skipped.append((path, str(err)))
            continue
        if int(meta.get("step", -1)) != step:
            skipped.append((path, f"{path} says step {meta.get('step')}, its name says {step}"))
            continue
        return step, path, skipped
    if skipped:
        raise CheckpointError(f"{run_dir} has no valid checkpoint: " + "; ".join(r for _, r in skipped))
    return None


#: param-group keys that choose an optimiser's implementation, not its state (kept at load)
_OPTIMIZER_IMPLEMENTATION = ("fused", "foreach", "capturable", "differentiable")


def load_checkpoint(
    path: str | Path,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None = None,
    rng: np.random.Generator | None = None,
) -> dict:
    """Restore ``model`` (and optionally ``optimizer``, RNGs) from ``path``; returns metadata."""
    tensors, meta = read_checkpoint(path)
    state = {k[len("model/"):]: v for k, v in tensors.items() if k.startswith("model/")}
    try:
        if hasattr(model, "load_learnable_state_dict"):
            model.load_learnable_state_dict(state)
        else:
            model.load_state_dict(state)
    except RuntimeError as err:
        raise CheckpointError(f"{path} does not match the model: {str(err).splitlines()[0]}") from err
    if optimizer is not None and "optim_groups" in meta:
        groups = json.loads(meta["optim_groups"])
        per_param: dict[int, dict] = {}
        for key, value in tensors.items():
            if key.startswith("optim/"):
                _, i, name = key.split("/", 2)
                per_param.setdefault(int(i), {})[name] = value
        # which kernel runs the update (fused, multi-tensor, ...) is the live optimiser's choice, not the
        # saved run's: a checkpoint of a CPU run resumes on a GPU and back
        for group, live in zip(groups, optimizer.param_groups):
            group.update({k: live[k] for k in _OPTIMIZER_IMPLEMENTATION if k in live})
        optimizer.load_state_dict({"state": per_param, "param_groups": groups})
    if "rng/torch" in tensors:
        torch.set_rng_state(tensors["rng/torch"])
    if rng is not None and "rng_numpy" in meta:
        rng.bit_generator.state = json.loads(meta["rng_numpy"])
    meta = dict(meta)
    meta["step"] = int(meta["step"])
    meta["config"] = json.loads(meta["config"])
    return meta
