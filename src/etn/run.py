"""The layout of a run folder (what ``etn train --out`` writes), and its readers and writers.

::

    RUN/config.json              the TrainConfig (JSON), written when the run starts
    RUN/ckpt-0001000.safetensors parameters + optimiser + RNG state at step 1000 (``etn.checkpoint``)
    RUN/metrics.jsonl            one JSON object per logged step or periodic evaluation
    RUN/events.out.tfevents.*    TensorBoard
    RUN/.lock                    held by the process writing the run (``etn.io.folder_lock``)

A metrics record is ``{"step": int, "loss": ..., "loss/pick": ..., ..., "time": float}`` for
training losses, and ``{"step": int, "eval/mean_reward": float, "eval/solved": float, "time":
float}`` for a periodic evaluation on *validation* seeds. ``time`` is the run's training time in
wall seconds when the record was written: the training loop's, periodic evaluations included,
from step 0, summed over the processes that trained it (a resumed run counts on from its
checkpoint's records; work redone after a kill is counted once). Runs written before etn
recorded it lack ``time``; resumed, they count from the resume. This module imports neither torch's models
nor the simulator, so deployment (``etn.policy``) can read a run without them.
"""

from __future__ import annotations

import json
from pathlib import Path

CONFIG_NAME = "config.json"
METRICS_NAME = "metrics.jsonl"

__all__ = ["CONFIG_NAME", "METRICS_NAME", "config_path", "metrics_path", "read_metrics", "append_metrics",
           "truncate_metrics", "eval_curve", "best_step", "train_seconds", "tensorboard_writer"]


def config_path(run_dir: str | Path) -> Path:
    return Path(run_dir) / CONFIG_NAME


def metrics_path(run_dir: str | Path) -> Path:
    return Path(run_dir) / METRICS_NAME


def read_metrics(run_dir: str | Path) -> list[dict]:
    """Every record of ``metrics.jsonl`` in order (a line cut by a killed writer is skipped)."""
    path = metrics_path(run_dir)
    records = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return records


def append_metrics(run_dir: str | Path, record: dict) -> None:
    """Append one record (flushed, so a reader sees it at once)."""
    with open(metrics_path(run_dir), "a") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()


def truncate_metrics(run_dir: str | Path, step: int) -> None:
    """Drop records logged after ``step`` (by a run killed before its next checkpoint), atomically."""
    path = metrics_path(run_dir)
    if not path.exists():
        return
    from etn.io import atomic_write_text

    kept = [json.dumps(r) for r in read_metrics(run_dir) if r.get("step", 0) <= step]
    atomic_write_text(path, "".join(k + "\n" for k in kept))


#: Decimal places at which two mean rewards are the same score. Rewards are float sums of
#: partial credits: the seven 1/7 steps of towers-of-hanoi add up to 0.9999999999999998, which
#: must tie with, and reach, 1.0.
SCORE_DECIMALS = 9


def score(reward: float) -> float:
    """``reward`` rounded to ``SCORE_DECIMALS``: what rewards are compared by (ties, thresholds)."""
    return round(float(reward), SCORE_DECIMALS)


def eval_curve(run_dir: str | Path) -> list[tuple[int, float]]:
    """(step, mean reward) of every periodic (validation) evaluation of a run."""
    return [(int(r["step"]), float(r["eval/mean_reward"])) for r in read_metrics(run_dir) if "eval/mean_reward" in r]


def best_step(run_dir: str | Path) -> int | None:
    """Step of the best periodic evaluation (ties: the earliest); None without evaluations."""
    best = None
    for step, reward in eval_curve(run_dir):
        if best is None or score(reward) > score(best[1]):
            best = (step, reward)
    return None if best is None else best[0]


def train_seconds(run_dir: str | Path, step: int | None = None) -> float:
    """The run's training time (wall seconds, see ``time`` above) up to step ``step``: that of its
    last record at or before ``step`` (default: its last record); 0.0 where none has ``time``."""
    times = [float(r["time"]) for r in read_metrics(run_dir) if "time" in r and (step is None or r["step"] <= step)]
    return times[-1] if times else 0.0


def tensorboard_writer(run_dir: str | Path):
    """A TensorBoard ``SummaryWriter`` logging into the run folder (None if unavailable)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # pragma: no cover - tensorboard is a dependency
        return None
    return SummaryWriter(log_dir=str(run_dir))
