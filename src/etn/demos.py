"""Oracle demonstrations: run the task's oracle on fixed seeds and store the good episodes.

Seeds follow Ravens (``demos.py``): train seeds are even (0, 2, 4, ...), test
seeds odd (1, 3, 5, ...). Each seed is tried once: ``np.random.seed(seed)``,
``env.reset(seed=seed)``, then ``oracle_action -> step`` until the episode
terminates, is truncated, the oracle gives up (``None``) or ``max_steps``
actions were taken. The episode is kept only if its total reward is above
0.99; a failed seed is skipped, never retried.

The environment
---------------
The generator drives any :class:`DemoEnv`: ``reset(seed=)``, ``step``,
``oracle_action``, ``max_steps`` and ``renderer``. ``etn.env.EtnEnv`` is one
(the default factory, :func:`make_demo_env`, builds it), and so is the tests'
physics-free stand-in. Episodes are written to a dataset folder in the format
of ``etn.data.episodes``, which owns storage; this module owns running them.

Resuming
--------
``generate`` counts *stored* episodes: asking for 4 where 2 are stored adds 2.
The folder's ``ledger.json`` (written atomically after every seed) holds the
task, the split, the next seed to try and the seeds that failed, so a re-run
continues exactly after the last seed handled. Because seeds are handled in
order (also with several workers), the stored seeds are always the first N
successful seeds, whatever the interruptions or the number of workers.

Several workers
---------------
``workers=K`` starts K spawned processes, each with its own environment. They
run seeds ahead of time; the main process takes the results in seed order and
is the only writer. A seed's episode depends only on the seed, so the files are
the same with any K.

On Ray
------
``ray="local"`` or a cluster address (``etn.cluster``) runs the episodes in ``workers``
Ray actors instead (one CPU each, each its own environment, wherever Ray places them).
Their results come back to this process, which writes them in seed order as above, so a
dataset made on a cluster is the same as one made here; only this machine needs the
output folder.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import importlib
import json
import multiprocessing
import os
import time
import traceback
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

from etn import geometry
from etn.data.episodes import (
    FORMAT_VERSION,
    LEDGER_NAME,
    DatasetError,
    Episode,
    EpisodeDir,
    clean_temp_files,
    episode_filename,
    etn_version,
    save_episode,
)
from etn.io import atomic_write_text, folder_lock

__all__ = ["SPLITS", "SUCCESS_THRESHOLD", "DemoEnv", "check_demo_env", "generate", "run_episode",
           "split_seeds", "make_demo_env", "resolve_factory", "read_ledger"]

#: First seed and seed step of each split (Ravens: train even, test odd).
SPLITS = {"train": (0, 2), "test": (1, 2)}
#: An episode is kept if its total reward is above this.
SUCCESS_THRESHOLD = 0.99
#: Give up after this many failed seeds in a row (a broken task or oracle).
MAX_CONSECUTIVE_FAILURES = 200
#: The default environment factory, ``"module:callable"`` taking ``(task, split)``.
DEFAULT_ENV_FACTORY = "etn.demos:make_demo_env"


def split_seeds(split: str) -> tuple[int, int]:
    """``(first_seed, step)`` of a split."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {sorted(SPLITS)}, got {split!r}")
    return SPLITS[split]


# --------------------------------------------------------------------------- environment
class DemoEnv(Protocol):
    """What the generator needs from an environment (``etn.env.EtnEnv`` is one).

    * ``reset(seed=s) -> (obs, info)``: the scene of seed ``s``. The episode must
      depend only on ``s`` and on the global ``np.random``, which the generator seeds
      with ``s`` just before (as Ravens does); that is what makes resumed and
      multi-worker datasets identical.
    * ``oracle_action() -> action | None``: the expert's action for the current
      state, ``{"pick": (x, y, theta), "place": (x, y, theta)}`` (world metres and
      radians), or ``None`` when it has none (the episode ends there).
    * ``step(action) -> (obs, reward, terminated, truncated, info)``, as gymnasium's;
      an episode's rewards sum to its score (kept if above ``SUCCESS_THRESHOLD``).
    * ``max_steps``: the most actions an episode takes.
    * ``renderer``: names what drew the observations; stored with every episode.
    * ``close()``, optional: called once the generator is done with the env.

    An observation is a mapping with ``color`` (uint8 (H, W, 3)) and ``depth``
    (float (H, W)); ``bounds`` (3, 2) and ``pixel_size`` default to ``etn.geometry``'s.
    Pass the environment itself, not a gymnasium wrapper (``env.unwrapped``).
    """

    max_steps: int
    renderer: str

    def reset(self, *, seed: int) -> tuple[Mapping[str, Any], dict]: ...

    def step(self, action: Mapping[str, Any]) -> tuple[Mapping[str, Any], float, bool, bool, dict]: ...

    def oracle_action(self) -> Mapping[str, Any] | None: ...


#: The members of :class:`DemoEnv` every environment must have (``close`` is optional).
DEMO_ENV_MEMBERS = ("reset", "step", "oracle_action", "max_steps", "renderer")


def check_demo_env(env) -> DemoEnv:
    """``env`` itself if it is a :class:`DemoEnv`, else a ``TypeError`` naming what it lacks."""
    name = type(env).__name__
    missing = [m for m in DEMO_ENV_MEMBERS if not hasattr(env, m)]
    if missing:
        hint = "; a gymnasium wrapper? pass env.unwrapped" if hasattr(env, "unwrapped") else ""
        raise TypeError(f"{name} cannot make demonstrations: it lacks {missing} (see etn.demos.DemoEnv){hint}")
    if not isinstance(env.renderer, str):
        raise TypeError(f"{name}.renderer must be a str naming the observations' renderer, "
                        f"got {type(env.renderer).__name__}: {env.renderer!r}")
    return env


def make_demo_env(task: str, split: str) -> DemoEnv:
    """The environment the generator uses: ``etn.env.EtnEnv(task, split=split)``."""
    from etn.env import EtnEnv

    return EtnEnv(task, split=split)


def resolve_factory(factory: str | Callable) -> Callable:
    """A callable from ``"module:callable"`` (or the callable itself)."""
    if callable(factory):
        return factory
    module, _, name = factory.partition(":")
    return getattr(importlib.import_module(module), name)


def _frame(obs) -> tuple[list, float]:
    """Bounds and pixel size of an observation, as the exact float64 constants of
    ``etn.geometry`` when they agree to float32 precision (the env reports float32)."""
    bounds = np.asarray(obs.get("bounds", geometry.BOUNDS), dtype=np.float64)
    pixel_size = float(obs.get("pixel_size", geometry.PIXEL_SIZE))
    if bounds.shape == geometry.BOUNDS.shape and np.allclose(bounds, geometry.BOUNDS, rtol=0, atol=1e-6):
        bounds = geometry.BOUNDS
    if abs(pixel_size - geometry.PIXEL_SIZE) < 1e-9:
        pixel_size = geometry.PIXEL_SIZE
    return bounds.tolist(), float(pixel_size)


def run_episode(env: DemoEnv, seed: int) -> dict[str, Any]:
    """Run the oracle on ``seed``; return the episode's arrays and facts (nothing is written).

    Returns a dict with ``color`` (T+1, H, W, 3), ``depth`` (T+1, H, W), ``state`` (T+1, S, 8) from
    ``info["state"]`` (``etn.state``; None when the env reports none), ``pick``/``place``
    (T, 3), ``rewards`` (T,), ``total_reward``, ``n_steps``, ``terminated``, ``truncated``,
    ``oracle_gave_up``, ``max_steps``, ``bounds``, ``pixel_size``, ``renderer``, and
    ``reset_s``/``steps_s`` (wall-clock seconds of the reset and of all steps with the oracle).

    Raises:
        TypeError: ``env`` is not a :class:`DemoEnv` (the message names what it lacks).
    """
    check_demo_env(env)
    max_steps = int(env.max_steps)
    seed = int(seed)
    t0 = time.perf_counter()
    np.random.seed(seed)  # as Ravens: the scene and the oracle draw from the global RNG
    obs, info = env.reset(seed=seed)
    t1 = time.perf_counter()
    colors, depths, picks, places, rewards = [], [], [], [], []
    states = []  # the ground-truth state (etn.state) of each observation, where the env reports it
    terminated = truncated = gave_up = False
    for _ in range(max_steps):
        action = env.oracle_action()
        if action is None:
            gave_up = True
            break
        colors.append(np.array(obs["color"], dtype=np.uint8, copy=True))
        depths.append(np.array(obs["depth"], dtype=np.float32, copy=True))
        states.append((info or {}).get("state"))
        picks.append(np.asarray(action["pick"], dtype=np.float64).reshape(3))
        places.append(np.asarray(action["place"], dtype=np.float64).reshape(3))
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(float(reward))
        if terminated or truncated:
            break
    t2 = time.perf_counter()
    colors.append(np.array(obs["color"], dtype=np.uint8, copy=True))
    depths.append(np.array(obs["depth"], dtype=np.float32, copy=True))
    states.append((info or {}).get("state"))
    rewards_arr = np.asarray(rewards, dtype=np.float32)
    bounds, pixel_size = _frame(obs)
    goal = obs.get("goal") if isinstance(obs, dict) else None  # goal-conditioned tasks: fixed per episode
    return {
        "seed": seed,
        "goal_color": None if goal is None else np.array(goal["color"], dtype=np.uint8, copy=True),
        "goal_depth": None if goal is None else np.array(goal["depth"], dtype=np.float32, copy=True),
        "color": np.stack(colors),
        "depth": np.stack(depths),
        "state": np.stack(states).astype(np.float32) if all(st is not None for st in states) else None,
        "pick": np.asarray(picks, dtype=np.float64).reshape(-1, 3),
        "place": np.asarray(places, dtype=np.float64).reshape(-1, 3),
        "rewards": rewards_arr,
        "total_reward": float(np.sum(np.asarray(rewards, dtype=np.float64))),
        "n_steps": len(picks),
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "oracle_gave_up": gave_up,
        "max_steps": max_steps,
        "bounds": bounds,
        "pixel_size": pixel_size,
        "renderer": env.renderer,
        "reset_s": t1 - t0,
        "steps_s": t2 - t1,
    }


def _to_episode(result: dict, task: str, split: str) -> Episode:
    return Episode(
        color=result["color"], depth=result["depth"], pick=result["pick"], place=result["place"],
        rewards=result["rewards"], seed=result["seed"], task=task, split=split, bounds=result["bounds"],
        goal_color=result.get("goal_color"), goal_depth=result.get("goal_depth"), state=result.get("state"),
        pixel_size=result["pixel_size"], renderer=result["renderer"], etn_version=etn_version(),
        extra={"max_steps": result["max_steps"], "terminated": result["terminated"],
               "truncated": result["truncated"], "oracle_gave_up": result["oracle_gave_up"],
               "source": "oracle"},
    )


# --------------------------------------------------------------------------- workers
_WORKER_ENV = None
_WORKER_INIT_ERROR = None


def _init_worker(task: str, split: str, factory: str | Callable) -> None:
    # An initializer that raises makes multiprocessing.Pool respawn workers forever, so a
    # failure is kept and reported by the first episode instead.
    global _WORKER_ENV, _WORKER_INIT_ERROR
    try:
        _WORKER_ENV = resolve_factory(factory)(task, split)
    except Exception as err:
        _WORKER_INIT_ERROR = (f"{type(err).__name__} while making the environment: {err}", traceback.format_exc())


def _worker_episode(seed: int) -> dict:
    if _WORKER_INIT_ERROR is not None:
        return {"seed": seed, "error": _WORKER_INIT_ERROR[0], "traceback": _WORKER_INIT_ERROR[1]}
    try:
        result = run_episode(_WORKER_ENV, seed)
    except Exception as err:  # re-raised in the main process with the seed and traceback
        return {"seed": seed, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc()}
    if result["total_reward"] <= SUCCESS_THRESHOLD:  # failures need not travel back with images
        result = {k: v for k, v in result.items() if k not in ("color", "depth", "state")}
    return result


class _InProcess:
    """The 1-worker path: no subprocess, the same interface as the pool."""

    def __init__(self, task, split, factory):
        self.env = resolve_factory(factory)(task, split)

    def submit(self, seed):
        return seed

    def result(self, handle):
        try:
            return run_episode(self.env, handle)
        except Exception as err:
            return {"seed": handle, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc()}

    def close(self):
        close = getattr(self.env, "close", None)  # optional (DemoEnv)
        if close is not None:
            close()


class _Pool:
    def __init__(self, task, split, factory, workers):
        if "forkserver" in multiprocessing.get_all_start_methods():
            # Workers fork from a clean server that has imported the simulator once (no
            # physics client exists there yet), so they start in a fraction of a spawn's time.
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(["etn.demos", "etn.env"])
        else:
            ctx = multiprocessing.get_context("spawn")
        self.pool = ctx.Pool(workers, initializer=_init_worker, initargs=(task, split, factory))

    def submit(self, seed):
        return self.pool.apply_async(_worker_episode, (seed,))

    def result(self, handle):
        return handle.get()

    def close(self):
        self.pool.terminate()
        self.pool.join()


class _EpisodeWorker:
    """A Ray actor's body: one environment, episodes by seed (as ``_InProcess``)."""

    def __init__(self, task, split, factory):
        import torch

        torch.set_num_threads(1)
        self.runner = _InProcess(task, split, factory)

    def run(self, seed):
        return self.runner.result(seed)


class _RayActors:
    """``workers`` Ray actors (``_EpisodeWorker``, one CPU each); seeds go round-robin."""

    def __init__(self, ray, task, split, factory, workers):
        self.ray = ray
        remote = ray.remote(num_cpus=1)(_EpisodeWorker)
        self.actors = [remote.remote(task, split, factory) for _ in range(workers)]
        self.submitted = 0

    def submit(self, seed):
        actor = self.actors[self.submitted % len(self.actors)]
        self.submitted += 1
        return seed, actor.run.remote(seed)

    def result(self, handle):
        seed, ref = handle
        try:
            return self.ray.get(ref)
        except self.ray.exceptions.RayError as err:  # the actor died (killed, out of memory, a lost node)
            first = (str(err).strip().splitlines() or [""])[0]
            return {"seed": seed, "error": f"{type(err).__name__}: {first}", "traceback": str(err)}

    def close(self):
        for actor in self.actors:
            self.ray.kill(actor)


# --------------------------------------------------------------------------- ledger
def read_ledger(out: os.PathLike | str) -> dict | None:
    """The generator's ledger of a dataset folder, or ``None`` if there is none."""
    path = Path(out) / LEDGER_NAME
    if not path.exists():
        return None
    try:
        ledger = json.loads(path.read_text())
        if not isinstance(ledger, dict):
            raise ValueError("not a JSON object")
        for key in ("task", "split", "next_seed", "failed_seeds"):
            if key not in ledger:
                raise ValueError(f"no {key!r}")
    except (ValueError, OSError) as err:
        raise DatasetError(path, f"unreadable generator ledger: {err}") from err
    return ledger


def _write_ledger(out: Path, ledger: dict) -> None:
    atomic_write_text(out / LEDGER_NAME, json.dumps(ledger, indent=1, sort_keys=True) + "\n")


# --------------------------------------------------------------------------- generate
@dataclasses.dataclass
class _Folder:
    """A dataset folder as ``generate`` found it, updated as seeds are handled."""

    out: Path
    task: str
    split: str
    step: int  # seed step of the split
    ledger: dict  # what ``ledger.json`` holds; ``failed_seeds`` and ``next_seed`` grow
    n_stored: int  # episodes in the folder
    index: int  # file index of the next episode
    renderer: str | None = None  # what drew the stored episodes (None: none stored yet)


def _check_request(task: str, split: str, episodes, workers, env_factory) -> tuple[int, int]:
    """``(episodes, workers)`` as ints; refuses bad counts and (default env) unknown tasks."""
    split_seeds(split)
    episodes, workers = int(episodes), int(workers)
    if episodes < 0:
        raise ValueError(f"episodes must be >= 0, got {episodes}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if env_factory == DEFAULT_ENV_FACTORY:  # check the task before anything is written
        from etn.tasks.registry import make_task

        make_task(task)
    return episodes, workers


def _resume(out: Path, task: str, split: str) -> _Folder:
    """Check the (locked) folder against ``task``/``split`` and find where to go on.

    Removes killed writers' temp files; refuses a ledger or episodes of another task
    or split, and stored seeds that are not ``split`` seeds (:class:`DatasetError`).
    The next seed is past both the last stored seed and the ledger's ``next_seed``.
    """
    first, step = split_seeds(split)
    clean_temp_files(out)
    ledger = read_ledger(out)
    if ledger is not None and (ledger["task"], ledger["split"]) != (task, split):
        raise DatasetError(out / LEDGER_NAME, f"this folder holds {ledger['task']!r} {ledger['split']!r} "
                                              f"demonstrations, not {task!r} {split!r}; use another --out")
    ds = EpisodeDir(out, task=task, split=split)
    stored_seeds = ds.seeds()
    wrong = [s for s in stored_seeds if (s - first) % step or s < first]
    if wrong:
        raise DatasetError(out, f"seeds {wrong[:5]} are not {split} seeds ({first}, {first + step}, ...)")
    next_seed = first
    if stored_seeds:
        next_seed = max(next_seed, max(stored_seeds) + step)
    failed_seeds = []
    if ledger is not None:
        next_seed = max(next_seed, int(ledger["next_seed"]))
        failed_seeds = [int(s) for s in ledger["failed_seeds"]]
    ledger = {"format_version": FORMAT_VERSION, "task": task, "split": split, "first_seed": first,
              "seed_step": step, "next_seed": next_seed, "failed_seeds": failed_seeds,
              "etn_version": etn_version()}
    renderer = ds.meta(len(ds) - 1)["renderer"] if len(ds) else None
    return _Folder(out, task, split, step, ledger, n_stored=len(ds), index=ds.next_index(), renderer=renderer)


def _handle(folder: _Folder, seed: int, result: dict) -> bool:
    """Store a successful episode or record a failed seed, then the ledger; True if stored."""
    if "error" in result:
        raise RuntimeError(f"{folder.task} seed {seed} raised {result['error']}\n{result['traceback']}")
    stored = result["total_reward"] > SUCCESS_THRESHOLD
    if folder.renderer not in (None, result["renderer"]):
        raise DatasetError(folder.out, f"its episodes were drawn by {folder.renderer!r}, this etn draws "
                                       f"{result['renderer']!r} (another camera or scenes); use another --out")
    if stored:
        save_episode(folder.out / episode_filename(folder.index, seed), _to_episode(result, folder.task, folder.split))
        folder.index += 1
        folder.n_stored += 1
    else:
        folder.ledger["failed_seeds"].append(seed)
    folder.ledger["next_seed"] = seed + folder.step
    _write_ledger(folder.out, folder.ledger)
    return stored


def _run_seeds(folder: _Folder, runner, episodes: int, lookahead: int, summary: dict, bar) -> None:
    """Run seeds from the ledger's ``next_seed`` on, in order, until ``folder`` holds ``episodes``.

    Keeps up to ``lookahead`` seeds submitted (never more than are still needed),
    takes the results in seed order and counts them in ``summary``.
    """
    pending: collections.deque = collections.deque()
    seed_to_submit = folder.ledger["next_seed"]
    consecutive_failures = 0
    while folder.n_stored < episodes:
        while len(pending) < min(lookahead, max(1, episodes - folder.n_stored)):
            pending.append((seed_to_submit, runner.submit(seed_to_submit)))
            seed_to_submit += folder.step
        seed, handle = pending.popleft()
        stored = _handle(folder, seed, runner.result(handle))
        summary["attempted"] += 1
        if summary["first_seed"] < 0:
            summary["first_seed"] = seed
        summary["last_seed"] = seed
        if stored:
            summary["new"] += 1
            consecutive_failures = 0
            if bar is not None:
                bar.update(1)
        else:
            summary["failed"] += 1
            consecutive_failures += 1
        if bar is not None:
            bar.set_postfix(seed=seed, failed=summary["failed"], refresh=False)
        if consecutive_failures >= MAX_CONSECUTIVE_FAILURES:
            raise RuntimeError(f"{folder.task}: the last {consecutive_failures} seeds all failed (up to seed "
                               f"{seed}); is the task or its oracle broken?")


@contextlib.contextmanager
def _runner(task, split, factory, workers, ray_address):
    """The episode runner: this process, a local pool, or Ray actors; closed after."""
    if ray_address is not None:
        from etn import cluster

        with cluster.connected(ray_address) as ray:
            runner = _RayActors(ray, task, split, factory, workers)
            try:
                yield runner
            finally:
                runner.close()
        return
    runner = _InProcess(task, split, factory) if workers == 1 else _Pool(task, split, factory, workers)
    try:
        yield runner
    finally:
        runner.close()


def generate(task: str, split: str, episodes: int, out: os.PathLike | str, workers: int = 1,
             progress: bool = True, env_factory: str | Callable = DEFAULT_ENV_FACTORY,
             ray: str | None = None, wait: bool = False) -> dict:
    """Fill ``out`` with ``episodes`` successful oracle episodes of ``task`` on ``split`` seeds.

    Resumable: episodes already in ``out`` count, and seeds already tried (stored
    or failed, see ``ledger.json``) are not tried again. A folder that holds
    another task or split is refused with a :class:`DatasetError` (a ``ValueError``).

    Args:
        task: task name (``etn.tasks.registry.task_names()``).
        split: ``"train"`` (seeds 0, 2, 4, ...) or ``"test"`` (seeds 1, 3, 5, ...).
        episodes: number of episodes the folder should hold when done (total, not extra).
        out: dataset folder, created if needed.
        workers: processes running episodes (each with its own environment).
        progress: show a tqdm bar (rate and ETA) on stderr.
        env_factory: ``"module:callable"`` (or a picklable callable) making a :class:`DemoEnv`
            from ``(task, split)``; the default builds ``etn.env.EtnEnv(task, split=split)``.
        ray: ``None`` (local processes), or ``"local"`` / a cluster address: the episodes
            run in ``workers`` Ray actors (module docstring, "On Ray").
        wait: when another process is filling ``out``, wait for it (then top up what is
            still missing) instead of raising ``etn.io.FolderLocked``.

    Returns:
        A flat summary dict (no task/split keys; the caller has them), e.g.
        ``{"out": "demos/x", "episodes": 4, "new": 2, "attempted": 2, "failed": 0,
        "first_seed": 4, "last_seed": 6, "next_seed": 8, "seconds": 1.2,
        "demos_per_s": 1.7, "workers": 1}``; ``etn.io.summary_line(summary)`` turns it into
        the one line ``out=demos/x episodes=4 new=2 attempted=2 failed=0 ...``.
        ``first_seed``/``last_seed`` are the seeds tried in this call (-1 if none).

    Raises:
        DatasetError: the folder holds another task/split, foreign or corrupt files.
        RuntimeError: an episode raised (the message has the seed and the worker's
            traceback), or ``MAX_CONSECUTIVE_FAILURES`` seeds in a row failed.
    """
    episodes, workers = _check_request(task, split, episodes, workers, env_factory)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DatasetError(out, "not a folder")
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with folder_lock(out, "`etn demos`", wait=wait):
        folder = _resume(out, task, split)
        summary = {"out": str(out), "episodes": folder.n_stored, "new": 0, "attempted": 0, "failed": 0,
                   "first_seed": -1, "last_seed": -1, "next_seed": folder.ledger["next_seed"], "seconds": 0.0,
                   "demos_per_s": 0.0, "workers": workers}
        if folder.n_stored >= episodes:
            summary["seconds"] = time.perf_counter() - start
            return summary
        _write_ledger(out, folder.ledger)
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=episodes, initial=folder.n_stored, unit="demo", desc=f"{task} {split}",
                       dynamic_ncols=True, smoothing=0.1)
        try:
            with _runner(task, split, env_factory, workers, ray) as runner:
                gen_start = time.perf_counter()
                _run_seeds(folder, runner, episodes, 1 if workers == 1 and ray is None else 2 * workers, summary, bar)
        finally:
            if bar is not None:
                bar.close()
        elapsed = time.perf_counter() - gen_start
        summary.update(episodes=folder.n_stored, next_seed=folder.ledger["next_seed"],
                       seconds=time.perf_counter() - start,
                       demos_per_s=summary["new"] / elapsed if elapsed > 0 else 0.0)
        return summary
