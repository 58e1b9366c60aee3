"""The sample-efficiency grid (``etn.bench.learn``) on Ray: ``etn bench learn ... --ray ADDRESS``.

Each cell (train -> validation -> test, ``learn.run_cell``) is one Ray task, and so is each
task's demonstrations (``learn.ensure_demos``), which that task's cells wait for. Resources are
declared per task: a cell takes ``max(1, eval_workers)`` CPUs and, with ``--device cuda`` (or
``auto`` on a cluster that has GPUs), one GPU; the demonstrations take ``workers`` CPUs. The
cells run where Ray places them, so ``root`` must be a folder every node sees (a shared file
system); on one machine any folder does.

* ``address``: ``"local"`` starts a Ray instance on this machine (stopped at the end); any
  other value is passed to ``ray.init`` (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``).
  When this process is already connected to Ray (``ray.is_initialized()``), that is used.
* Finished cells (their run folder holds the result) are skipped without a task, as in the
  serial benchmark; an unfinished run folder resumes from its last checkpoint.
* A failed task (an exception, or its worker died) is retried once; if it fails again it is
  reported (``GridFailure``) and the other cells go on. A task whose demonstrations failed
  twice reports all its cells failed.
* A progress line after every change: ``grid: D done, R running, F failed, W waiting (of N)``
  (running: submitted to Ray and not finished; waiting: for their demonstrations).
* At the end the table is printed from the run folders.

Ray is reached through ``etn.cluster`` (an optional extra: ``pip install -e ".[ray]"``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from etn.bench import learn
from etn.cluster import connected
from etn.config import TrainConfig

#: Attempts per Ray task: the first run and one retry.
ATTEMPTS = 2


@dataclass
class GridFailure:
    """A cell that failed ``attempts`` times; ``error`` is the last failure, in one line."""

    task: str
    agent: str
    demos: int
    out: str
    attempts: int
    error: str

    def line(self) -> str:
        return (f"{self.task}/{self.agent}/{self.demos} demos failed {self.attempts} times "
                f"({self.out}): {self.error}")


# --------------------------------------------------------------------------- the tasks (run in Ray workers)
def _threads() -> None:
    """One torch thread per CPU that Ray gave this task."""
    import ray
    import torch

    cpus = ray.get_runtime_context().get_assigned_resources().get("CPU", 1)
    torch.set_num_threads(max(1, int(cpus)))


def _demos_task(task: str, n: int, root: str, workers: int) -> str:
    _threads()
    return str(learn.ensure_demos(task, n, Path(root) / "data", workers=workers, progress=False))


def _cell_task(config: dict, test_episodes: int) -> dict:
    _threads()
    cell = learn.run_cell(TrainConfig.from_dict(config), test_episodes, progress=False)
    return dataclasses.asdict(cell)


def _one_line(err: BaseException) -> str:
    """The original error of a failed Ray task (``RayTaskError.cause``), in one line."""
    cause = getattr(err, "cause", None) or err
    text = str(cause).strip().splitlines()
    return f"{type(cause).__name__}: {text[0] if text else ''}".rstrip(": ")


# --------------------------------------------------------------------------- the driver
def _gpus(ray, device: str) -> float:
    if device.startswith("cuda"):
        return 1
    if device == "auto":
        return 1 if ray.cluster_resources().get("GPU", 0) >= 1 else 0
    return 0


def run(
    configs: list[TrainConfig],
    test_episodes: int,
    root: str | Path,
    address: str = "local",
    workers: int = 1,
    num_cpus: int | None = None,
    echo=print,
    record: str | Path | None = None,
) -> tuple[list[learn.LearnCell], list[GridFailure]]:
    """Run the cells ``configs`` (``learn.grid``) as Ray tasks; (finished cells, failures).

    ``num_cpus`` caps a local instance's CPUs (default: all). ``echo`` prints the progress
    lines. The cells are returned in the grid's order, read from the run folders; with
    ``record``, the driver appends each finished cell to that file (``learn.keep_record``).
    """
    root = str(Path(root).resolve())
    configs = [dataclasses.replace(c, data=str(Path(c.data).resolve()), out=str(Path(c.out).resolve()))
               for c in configs]
    with connected(address, num_cpus) as ray:
        failures = _drive(ray, configs, test_episodes, root, workers, echo)
    finished = [(config, learn.finished_cell(config, test_episodes)) for config in configs]
    cells = [cell for _, cell in finished if cell is not None]
    if record is not None:
        for config, cell in finished:
            if cell is not None:
                learn.keep_record(record, config, cell, test_episodes)
    if cells:
        learn.print_table(cells)
    return cells, failures


def _drive(ray, configs, test_episodes, root, workers, echo) -> list[GridFailure]:
    todo = [c for c in configs if learn.finished_cell(c, test_episodes) is None]
    skipped = len(configs) - len(todo)
    if skipped:
        echo(f"grid: {skipped} of {len(configs)} cells already finished, skipped")
    demos_remote = ray.remote(_demos_task).options(num_cpus=workers, max_retries=0)
    cell_remote = ray.remote(_cell_task)
    cell_gpus = _gpus(ray, configs[0].device) if configs else 0

    waiting: dict[str, list[TrainConfig]] = {}  # task -> its cells waiting for the demonstrations
    for config in todo:
        waiting.setdefault(config.task, []).append(config)
    pending = {}  # ObjectRef -> ("demos", task, attempt) | ("cell", config, attempt)

    def submit_demos(task, attempt):
        n = max(c.demos for c in waiting[task])
        pending[demos_remote.remote(task, n, root, workers)] = ("demos", task, attempt)

    def submit_cell(config, attempt):
        ref = cell_remote.options(num_cpus=max(1, config.eval_workers), num_gpus=cell_gpus, max_retries=0).remote(
            config.to_dict(), test_episodes)
        pending[ref] = ("cell", config, attempt)

    for task in waiting:
        submit_demos(task, 1)
    done, failures = skipped, []

    def progress():
        running = sum(1 for kind, *_ in pending.values() if kind == "cell")
        queued = sum(len(v) for v in waiting.values())
        echo(f"grid: {done} done, {running} running, {len(failures)} failed, {queued} waiting (of {len(configs)})")

    progress()
    while pending:
        (ref,), _ = ray.wait(list(pending), num_returns=1)
        kind, what, attempt = pending.pop(ref)
        try:
            ray.get(ref)
            error = None
        except Exception as err:  # RayTaskError (the task raised) or a dead worker / node
            error = _one_line(err)
        if kind == "demos":
            if error is None:
                for config in waiting.pop(what):
                    submit_cell(config, 1)
            elif attempt < ATTEMPTS:
                echo(f"grid: the demonstrations of {what} failed ({error}); retrying")
                submit_demos(what, attempt + 1)
            else:
                failures += [GridFailure(c.task, c.agent, c.demos, c.out, attempt, f"its demonstrations: {error}")
                             for c in waiting.pop(what)]
        elif error is None:
            done += 1
        elif attempt < ATTEMPTS:
            echo(f"grid: {what.task}/{what.agent}/{what.demos} demos failed ({error}); retrying")
            submit_cell(what, attempt + 1)
        else:
            failures.append(GridFailure(what.task, what.agent, what.demos, what.out, attempt, error))
            echo(f"grid: {failures[-1].line()}")
        progress()
    return failures
