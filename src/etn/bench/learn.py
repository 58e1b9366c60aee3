"""Sample-efficiency benchmark: the paper's Table 1 layout (task x number of demos).

For every task and number of demonstrations, each agent is trained on the same
demonstrations with the same budget (SGD steps, batch size, seed). During
training it is evaluated every ``eval_every`` steps on validation seeds; the
best checkpoint (the paper reports the best score during training) is then
evaluated on ``test_episodes`` unseen test seeds (1, 3, 5, ...), which were not
used to choose it. Reported: that test score, the step of the checkpoint, and
the wall time of training (from step 0, summed over the processes that trained the
run, ``etn.run.train_seconds``).

This is a benchmark, not a test: on the CPU a cell takes minutes to hours.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from etn.config import DEFAULT_LR, TrainConfig
from etn.io import atomic_write_text

#: A finished cell's result, kept in its run folder so that re-running the benchmark
#: (e.g. to print one table of cells run separately) trains and evaluates nothing again.
CELL_FILE = "bench-learn-cell.json"


@dataclass
class LearnCell:
    task: str
    agent: str
    demos: int
    steps: int
    test_reward: float
    test_solved: float
    best_step: int
    val_reward: float
    seconds: float
    commit: str | None = None  # of the etn source that trained and tested it (None: not recorded)


def _cached_cell(out: Path, test_episodes: int) -> LearnCell | None:
    """The stored result of a finished cell in run folder ``out``, if it used as many test episodes."""
    try:
        stored = json.loads((out / CELL_FILE).read_text())
    except (OSError, ValueError):
        return None
    if stored.pop("test_episodes", None) != test_episodes:
        return None
    return LearnCell(**{f.name: stored[f.name] for f in fields(LearnCell) if f.name in stored})


def demo_folder(root: str | Path, task: str) -> Path:
    """The grid's training demonstrations of ``task`` under benchmark folder ``root``."""
    return Path(root) / "data" / f"{task}-train"


def ensure_demos(task: str, n: int, root: Path, workers: int = 1, progress: bool = True) -> Path:
    """A folder with at least ``n`` training demonstrations of ``task`` (generated if needed).

    ``root`` is the folder of the demonstration folders (``demo_folder``'s ``root / "data"``).
    Another process filling the same folder (a second benchmark on the task) is waited for.
    """
    from etn.demos import generate

    out = root / f"{task}-train"
    generate(task, "train", n, out, workers=workers, progress=progress, wait=True)
    return out


def grid(
    tasks: list[str],
    demos: list[int],
    agents: list[str],
    steps: int,
    eval_every: int,
    eval_episodes: int,
    root: str | Path = "bench-learn",
    batch_size: int = 1,
    size: str = "lite",
    seed: int = 0,
    device: str = "auto",
    lr: float | None = None,
    lr_schedule: str = "constant",
    eval_workers: int = 1,
    stop_at: float | None = 1.0,
    place_border: str = TrainConfig.place_border,
    unet_head_input: str = TrainConfig.unet_head_input,
) -> list[TrainConfig]:
    """The cells of the benchmark, one ``TrainConfig`` each, task by task (the table's order).

    A cell's run folder is ``root/runs/<task>-<agent>-<n>demos-<steps>steps-s<seed>[settings]``;
    cells of one task share ``demo_folder(root, task)``. Unknown tasks or agents are a
    ``ValueError`` naming the valid ones, before anything runs. ``stop_at`` (``TrainConfig``):
    by default a cell stops at its first perfect validation score, which its best checkpoint
    would be anyway (ties go to the earliest); None trains every cell for all ``steps``.
    ``place_border``, ``unet_head_input``: those ``TrainConfig`` fields of every cell. ``lr``:
    Adam's rate for every cell; None: each agent's own (``AgentSpec.lr``).
    """
    from etn.agents.registry import spec
    from etn.tasks.registry import task_class

    for task in tasks:
        task_class(task)
    own_rates = {agent: spec(agent).lr for agent in agents}  # a ValueError naming the valid agents
    rates = own_rates if lr is None else dict.fromkeys(agents, lr)
    root = Path(root)
    # runs with other settings than the defaults get their own folders (a rate other than
    # DEFAULT_LR does, whether the command or the agent sets it)
    settings = "" if lr_schedule == "constant" else f"-{lr_schedule}"
    settings += "" if place_border == TrainConfig.place_border else f"-border-{place_border}"
    settings += "" if unet_head_input == TrainConfig.unet_head_input else f"-head-{unet_head_input}"
    return [
        TrainConfig(
            task=task, data=str(demo_folder(root, task)), agent=agent, size=size, demos=n, steps=steps,
            out=str(root / "runs" / f"{task}-{agent}-{n}demos-{steps}steps-s{seed}{lr_suffix(rates[agent])}"
                                    f"{settings}"),
            batch_size=batch_size, lr=rates[agent], lr_schedule=lr_schedule, seed=seed, device=device,
            eval_every=eval_every, eval_episodes=eval_episodes, eval_workers=eval_workers, stop_at=stop_at,
            place_border=place_border, unet_head_input=unet_head_input,
        )
        for task in tasks for n in demos for agent in agents
    ]


def lr_suffix(lr: float) -> str:
    """The run-folder suffix of Adam rate ``lr``: "" for ``DEFAULT_LR``, else "-lr<lr>" ("-lr0.0003")."""
    return "" if lr == DEFAULT_LR else f"-lr{lr:g}"


def finished_cell(config: TrainConfig, test_episodes: int) -> LearnCell | None:
    """The stored result of ``config``'s cell, if it finished with ``test_episodes`` test episodes.

    ``ValueError`` when the folder's run has other networks (``TrainConfig.MODEL_FIELDS`` that the
    agent uses, e.g. a run saved before a default changed), rather than its result passing for this cell's.
    """
    from etn.train import check_same_networks

    check_same_networks(config.out, config.agent, config.model_fields())
    return _cached_cell(Path(config.out), test_episodes)


def cell_record(config: TrainConfig, cell: LearnCell, test_episodes: int) -> dict:
    """``cell`` of ``config`` as a learn record (``etn.bench.report``: settings, test score, validation curve)."""
    from etn.agents.registry import unused_settings
    from etn.run import eval_curve

    extra = {} if config.place_border == TrainConfig.place_border else {"place_border": config.place_border}
    if "unet_head_input" not in unused_settings(config.agent):  # absent: "relu", every record before the field
        extra["unet_head_input"] = config.unet_head_input
    return {
        **extra, "task": cell.task, "agent": cell.agent, "demos": cell.demos, "steps": cell.steps,
        "batch_size": config.batch_size, "lr": config.lr, "size": config.size, "seed": config.seed,
        "test_reward": round(100 * cell.test_reward, 1), "test_solved": round(100 * cell.test_solved, 1),
        "test_episodes": test_episodes, "best_step": cell.best_step,
        "validation": {str(step): round(100 * reward, 1) for step, reward in eval_curve(config.out)},
        "train_minutes": round(cell.seconds / 60, 1), "commit": cell.commit,
    }


def keep_record(path: str | Path, config: TrainConfig, cell: LearnCell, test_episodes: int) -> None:
    """Append ``cell``'s record to the JSON-lines file ``path`` unless it already holds it."""
    from etn.bench.report import append_record, has_record

    entry = cell_record(config, cell, test_episodes)
    if not has_record(path, entry):
        append_record(path, entry)


def run_cell(config: TrainConfig, test_episodes: int, progress: bool = True) -> LearnCell:
    """One cell: train (resuming its run folder), take the best validation checkpoint, test it.

    The demonstrations must exist (``ensure_demos``). The result is written atomically to
    the run folder (``CELL_FILE``), so a finished cell is never run again (``finished_cell``).
    The test evaluation uses ``config.eval_workers`` processes.
    """
    from etn.bench.report import source_commit
    from etn.evaluate import evaluate_agent
    from etn.policy import load_agent
    from etn.run import best_step, eval_curve
    from etn.train import train

    out = Path(config.out)
    seconds = train(config, progress=progress)["train_seconds"]  # from step 0, however often it was resumed
    step = best_step(out)
    val = dict(eval_curve(out))[step]
    net, coder, saved, step = load_agent(out, str(step), config.device)
    test = evaluate_agent(net, coder, config.task, test_episodes, next(net.parameters()).device.type,
                          progress=progress, workers=config.eval_workers, config=saved)
    cell = LearnCell(config.task, config.agent, config.demos, config.steps, test["mean_reward"], test["solved"],
                     step, val, seconds, source_commit())
    atomic_write_text(out / CELL_FILE, json.dumps({**asdict(cell), "test_episodes": test_episodes}))
    return cell


def run(
    tasks: list[str],
    demos: list[int],
    agents: list[str],
    steps: int,
    eval_every: int,
    eval_episodes: int,
    test_episodes: int = 100,
    root: str | Path = "bench-learn",
    batch_size: int = 1,
    size: str = "lite",
    seed: int = 0,
    device: str = "auto",
    workers: int = 1,
    lr: float | None = None,
    lr_schedule: str = "constant",
    eval_workers: int = 1,
    record: str | Path | None = None,
    stop_at: float | None = 1.0,
    place_border: str = TrainConfig.place_border,
    unet_head_input: str = TrainConfig.unet_head_input,
) -> list[LearnCell]:
    """Every cell of the grid in this process, one after another (``etn.bench.ray_grid``: on Ray).

    ``workers``: processes for the demonstrations; ``eval_workers``: for each evaluation.
    ``record``: a JSON-lines file each cell is appended to as it finishes, unless it holds it
    already (``keep_record``; the format: ``etn.bench.report``).
    """
    configs = grid(tasks, demos, agents, steps, eval_every, eval_episodes, root, batch_size, size, seed, device,
                   lr, lr_schedule, eval_workers, stop_at, place_border, unet_head_input)
    cells: list[LearnCell] = []
    for task in tasks:
        mine = [c for c in configs if c.task == task]
        ensure_demos(task, max(c.demos for c in mine), Path(root) / "data", workers=workers)
        for config in mine:
            cell = finished_cell(config, test_episodes) or run_cell(config, test_episodes)
            if record is not None:
                keep_record(record, config, cell, test_episodes)
            cells.append(cell)
            print_table(cells)
    return cells


def print_table(cells: list[LearnCell]) -> None:
    """Rows: agents; columns: task x demos; entries: best mean reward in percent."""
    from rich.console import Console
    from rich.table import Table

    columns = sorted({(c.task, c.demos) for c in cells}, key=lambda td: (td[0], td[1]))
    agents = list(dict.fromkeys(c.agent for c in cells))
    table = Table(title="Success rate (mean reward on unseen test seeds, %, best checkpoint) vs demonstrations")
    table.add_column("agent")
    for task, n in columns:
        table.add_column(f"{task}\n{n} demo{'s' if n > 1 else ''}", justify="right")
    by_key = {(c.agent, c.task, c.demos): c for c in cells}
    for agent in agents:
        row = [agent]
        for task, n in columns:
            c = by_key.get((agent, task, n))
            row.append("" if c is None else f"{100 * c.test_reward:.1f}\n@{c.best_step} ({c.seconds / 60:.1f} min)")
        table.add_row(*row)
    Console().print(table)
