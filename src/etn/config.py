"""Typed configuration of a training run, saved as JSON next to every checkpoint."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path


#: Adam's learning rate for every agent but those whose ``AgentSpec.lr`` says otherwise
#: (transporter-goal-split). The paper (and Ravens) use 1e-4; on block-insertion with 1 demo
#: (lite, docs/CONVERGENCE.md) 1e-3 reached 100% of the test seeds after 10 SGD steps where
#: 1e-4 had 0% (3e-4: 70%), and the Transporter baseline trains at the same rate.
DEFAULT_LR = 1e-3

#: learning-rate schedules over a run's ``steps``: "constant", or "cosine" (from ``lr`` at
#: step 1 down to ``lr * COSINE_FLOOR`` at the last step)
LR_SCHEDULES = ("constant", "cosine")
COSINE_FLOOR = 0.01


@dataclass
class TrainConfig:
    """Everything that defines a training run.

    ``gripper`` (the task's end effector) and ``state_slots`` (its ground-truth state's size, for
    the GT-state agents) are filled from the task when the run starts, so a saved run can
    rebuild its networks without the simulator.
    """

    task: str
    data: str
    out: str
    agent: str = "equivariant"
    size: str = "lite"
    demos: int = 1
    steps: int = 1000
    batch_size: int = 1
    #: Adam's learning rate; None: the agent's (``etn.agents.registry.AgentSpec.lr``), filled in
    #: when the config is made, so a saved run always states the rate it trained at
    lr: float | None = None
    lr_schedule: str = "constant"
    augment: bool = True
    seed: int = 0
    device: str = "auto"
    eval_every: int = 0
    eval_episodes: int = 10
    #: periodic evaluations use odd seeds from here (validation), apart from the
    #: test seeds 1, 3, 5, ... that `etn evaluate` reports on
    eval_seed_start: int = 10001
    save_every: int = 0
    #: stop training at the first periodic evaluation whose mean reward is >= this (None: run
    #: every step). With 1.0, a benchmark's best checkpoint (ties: the earliest) is the one it
    #: would pick from the whole run, so stopping there saves time and changes no result
    stop_at: float | None = None
    #: processes for each periodic evaluation (``etn.evaluate``: same rewards as 1, each worker
    #: with its own simulator and one torch thread); an execution setting, not part of the run
    eval_workers: int = 1
    gripper: bool = False
    #: slots of the task's ground-truth state (``etn.state``) for the GT-state agents, filled
    #: from the task when the run starts (like ``gripper``); 0 for the agents that see images
    state_slots: int = 0
    #: what the equivariant networks' convolutions see past the image edge
    #: (``etn.nn.equivariant.PADDINGS``): ``ModelConfig.padding``'s default, "replicate" (kept
    #: here as a literal so that this module does not import torch); "zeros" is Ravens' and the
    #: authors' choice, and what every run saved before this field existed used (``from_dict``)
    padding: str = "replicate"
    #: where the equivariant place pads the scene by the crop radius
    #: (``etn.models.config.PLACE_BORDERS``): ``ModelConfig.place_border``'s default, "features"
    #: (its features), or "input" (phi on the padded scene: what every run saved before this
    #: field existed did, ``from_dict``)
    place_border: str = "features"
    #: what the last conv of the equivariant U-Nets reads (``etn.nn.unet.HEAD_INPUTS``):
    #: ``ModelConfig.unet_head_input``'s default, "leaky" (the last block's leaky ReLU), "sum"
    #: (before its ReLU), or "relu" (what every run saved before this field existed did, ``from_dict``)
    unet_head_input: str = "leaky"
    #: the networks' arithmetic (``etn.precision.PRECISIONS``): "fp32" (exact symmetry), or "bf16"
    #: autocast (about 2x the convolution throughput where the hardware has bfloat16); an
    #: execution setting, so a resume may change it, and the policy acts at it unless told otherwise
    precision: str = "fp32"
    version: int = field(default=1)

    #: fields that may differ when a run is resumed (they do not change the model or data)
    #: fields of older run configs that are ignored when loading (the networks own them now)
    LEGACY_FIELDS = ("n_rotations", "n_pick_angles")
    RESUMABLE_CHANGES = ("steps", "eval_every", "eval_episodes", "eval_seed_start", "save_every", "eval_workers",
                         "device", "out", "stop_at", "precision")
    #: the ``etn.models.config.ModelConfig`` fields a run sets (``model_fields``); ModelConfig
    #: validates them and the registries build the networks with them
    MODEL_FIELDS = ("padding", "place_border", "unet_head_input")

    def __post_init__(self) -> None:
        if self.lr is None:
            from etn.agents.registry import spec

            self.lr = spec(self.agent).lr  # a ValueError naming the valid agents
        if not float(self.lr) > 0:
            raise ValueError(f"lr must be a positive learning rate, got {self.lr}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {self.lr_schedule!r}")
        if int(self.eval_workers) < 1:
            raise ValueError(f"eval_workers must be >= 1, got {self.eval_workers}")
        if self.stop_at is not None and not 0 < float(self.stop_at) <= 1:
            raise ValueError(f"stop_at is a mean reward in (0, 1], got {self.stop_at}")
        from etn.models.config import ModelConfig
        from etn.precision import check_precision

        check_precision(self.precision)
        ModelConfig(**self.model_fields())  # its one-line errors name a bad value

    def model_fields(self) -> dict:
        """The run's ``ModelConfig`` fields (``MODEL_FIELDS``), for ``etn.agents.registry.build_networks``."""
        return {name: getattr(self, name) for name in self.MODEL_FIELDS}

    def lr_at(self, step: int) -> float:
        """Adam's learning rate for SGD step ``step`` (1-based) of this run."""
        if self.lr_schedule == "constant" or self.steps <= 1:
            return self.lr
        progress = min(max(step - 1, 0) / (self.steps - 1), 1.0)
        return self.lr * (COSINE_FLOOR + (1 - COSINE_FLOOR) * 0.5 * (1 + math.cos(math.pi * progress)))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        # Runs written before the bin counts had one owner (the networks) stored them here too.
        data = {k: v for k, v in data.items() if k not in cls.LEGACY_FIELDS}
        # Runs saved before the padding was a setting zero-padded their networks.
        data.setdefault("padding", "zeros")
        data.setdefault("place_border", "input")
        data.setdefault("unet_head_input", "relu")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown config fields: {', '.join(unknown)}")
        return cls(**data)

    def save(self, path: str | Path) -> None:
        from etn.io import atomic_write_text

        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "TrainConfig":
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"cannot read run config {path}: {err}") from err
        return cls.from_dict(data)

    def differences(self, other: "TrainConfig") -> list[str]:
        """Fields (other than the resumable ones) whose values differ."""
        a, b = self.to_dict(), other.to_dict()
        # a schedule over the run's length makes its length part of the run
        resumable = [k for k in self.RESUMABLE_CHANGES if not (k == "steps" and self.lr_schedule != "constant")]
        return [k for k in a if k not in resumable and a[k] != b[k]]


def resolve_device(device: str) -> str:
    """'auto' -> 'cuda' when available, else 'cpu'; validates explicit choices."""
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise ValueError(f"device must be auto, cpu or cuda, got {device!r}")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was requested but CUDA is not available")
    return device
