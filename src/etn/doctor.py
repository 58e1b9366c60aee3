"""``etn doctor``: verify a run folder or a demonstration folder before trusting it.

A run folder passes when its ``config.json`` reads, every checkpoint reads, matches its
checksum, has finite parameters, carries its own step and a config equal to the folder's
(up to the fields a resume may change), and loads into the networks that config builds
(which also checks the bin counts against the networks). A dataset passes when every
episode file reads (the zip's CRC of every array), validates (shapes, dtypes, bounds) and
belongs to the folder's task and split. Leftover temporary files of killed writers are
reported in both.

``diagnose(path) -> Diagnosis``; the CLI prints ``Diagnosis.line()`` and exits non-zero
when there are problems.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from etn.io import temp_files
from etn.run import config_path


@dataclass
class Diagnosis:
    path: Path
    kind: str  # "run" or "dataset"
    checked: int = 0  # checkpoints or episodes verified
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def line(self) -> str:
        what = "checkpoints" if self.kind == "run" else "episodes"
        head = f"{self.kind} {self.path}: {self.checked} {what} verified"
        if self.notes:
            head += f" ({'; '.join(self.notes)})"
        if self.ok:
            return f"ok: {head}"
        return f"FAILED: {head}; {len(self.problems)} problem(s): " + "; ".join(self.problems)


def diagnose(path: str | Path) -> Diagnosis:
    """Verify ``path`` (a run folder or a dataset folder); see the module docstring."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"nothing at {path}")
    if not path.is_dir():
        raise ValueError(f"{path} is a file; pass a run folder or a dataset folder")
    from etn.checkpoint import list_checkpoints

    if config_path(path).exists() or list_checkpoints(path):
        diag = _diagnose_run(path)
    else:
        diag = _diagnose_dataset(path)
    temps = temp_files(path)
    if temps:
        diag.problems.append(f"{len(temps)} temporary file(s) left by a killed writer ({temps[0].name}; "
                             "the next `etn train`/`etn demos` in this folder removes them)")
    return diag


def _diagnose_run(path: Path) -> Diagnosis:
    from etn.agents.registry import build_agent
    from etn.checkpoint import CheckpointError, list_checkpoints, load_checkpoint
    from etn.config import TrainConfig

    diag = Diagnosis(path, "run")
    try:
        config = TrainConfig.load(config_path(path))
    except ValueError as err:
        diag.problems.append(str(err))
        return diag
    try:
        agent, _ = build_agent(config)
    except ValueError as err:
        diag.problems.append(f"config.json: {err}")
        return diag
    checkpoints = list_checkpoints(path)
    if not checkpoints:
        diag.problems.append("no checkpoints")
    for step, ckpt in checkpoints:
        try:
            meta = load_checkpoint(ckpt, agent)
        except CheckpointError as err:
            diag.problems.append(str(err))
            continue
        if meta["step"] != step:
            diag.problems.append(f"{ckpt.name} says step {meta['step']}")
            continue
        try:
            saved = TrainConfig.from_dict(meta["config"])
        except (TypeError, ValueError) as err:
            diag.problems.append(f"{ckpt.name}: unreadable config ({err})")
            continue
        diff = saved.differences(config)
        if diff:
            diag.problems.append(f"{ckpt.name} was trained with another config (differs in: {', '.join(diff)})")
            continue
        diag.checked += 1
    if checkpoints:
        diag.notes.append(f"steps {checkpoints[0][0]}..{checkpoints[-1][0]}, {config.agent} on {config.task}")
    return diag


def _diagnose_dataset(path: Path) -> Diagnosis:
    from etn.data.episodes import DatasetError, EpisodeDir, load_episode

    diag = Diagnosis(path, "dataset")
    ledger = None
    try:
        ledger = json.loads((path / "ledger.json").read_text())
    except FileNotFoundError:
        pass
    except (OSError, ValueError) as err:
        diag.problems.append(f"ledger.json is unreadable: {err}")
    try:
        episodes = EpisodeDir(path)
    except (DatasetError, OSError, ValueError) as err:
        diag.problems.append(str(err))
        return diag
    if len(episodes) == 0:
        diag.problems.append("no episode files (not a run folder either: no config.json)")
    tasks = set()
    for file in episodes.paths():
        try:
            ep = load_episode(file)
            ep.validate()
        except (DatasetError, OSError, ValueError) as err:
            diag.problems.append(f"{file.name}: {err}")
            continue
        tasks.add((ep.task, ep.split))
        if ledger and (ep.task, ep.split) != (ledger.get("task"), ledger.get("split")):
            diag.problems.append(f"{file.name} holds {ep.task} {ep.split}, the ledger says "
                                 f"{ledger.get('task')} {ledger.get('split')}")
            continue
        diag.checked += 1
    if len(tasks) > 1:
        diag.problems.append(f"episodes of several tasks/splits: {sorted(tasks)}")
    if tasks:
        diag.notes.append(", ".join(f"{t} {s}" for t, s in sorted(tasks)))
    return diag
