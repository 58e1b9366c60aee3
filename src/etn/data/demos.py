"""Oracle demonstrations: run the task's oracle on fixed seeds and store the good episodes.

Seeds follow Ravens (``demos.py``): train seeds are even (0, 2, 4, ...), test
seeds odd (1, 3, 5, ...). Each seed is tried once: ``np.random.seed(seed)``,
``env.reset(seed=seed)``, then ``oracle_action -> step`` until the episode
terminates, is truncated, the oracle gives up (``None``) or ``max_steps``
actions were taken. The episode is kept only if its total reward is above
0.99; a failed seed is skipped, never retried.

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
"""

from __future__ import annotations

import collections
import importlib
import json
import multiprocessing
import os
import time
import traceback
from pathlib import Path
from typing import Any, Callable

import numpy as np

from etn import geometry
from etn.io import folder_lock, summary_line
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

__all__ = ["SPLITS", "SUCCESS_THRESHOLD", "generate", "run_episode", "split_seeds", "resolve_factory",
           "read_ledger"]

#: First seed and seed step of each split (Ravens: train even, test odd).
SPLITS = {"train": (0, 2), "test": (1, 2)}
#: An episode is kept if its total reward is above this.
SUCCESS_THRESHOLD = 0.99
#: Give up after this many failed seeds in a row (a broken task or oracle).
MAX_CONSECUTIVE_FAILURES = 200
#: The default environment factory, ``"module:callable"`` taking ``(task, split)``.
DEFAULT_ENV_FACTORY = "etn.data.demos:make_demo_env"


def split_seeds(split: str) -> tuple[int, int]:
    """``(first_seed, step)`` of a split."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {sorted(SPLITS)}, got {split!r}")
    return SPLITS[split]


# --------------------------------------------------------------------------- environment
def make_demo_env(task: str, split: str):
    """The environment the generator uses: ``etn.env.EtnEnv(task, split=split)``."""
    from etn.env import EtnEnv

    return EtnEnv(task, split=split)


def resolve_factory(factory: str | Callable) -> Callable:
    """A callable from ``"module:callable"`` (or the callable itself)."""
    if callable(factory):
        return factory
    module, _, name = factory.partition(":")
    return getattr(importlib.import_module(module), name)


def _max_steps(env) -> int:
    inner = getattr(env, "unwrapped", env)
    for obj in (inner, getattr(inner, "task", None)):
        value = getattr(obj, "max_steps", None)
        if value is not None:
            return int(value)
    raise AttributeError(f"{type(inner).__name__} has no max_steps (nor env.task.max_steps)")


def _renderer(env) -> str:
    """What drew the observations: ``env.renderer`` (or its task's/world's), else
    ``etn.sim.camera.RENDERER``, else the camera module and the PyBullet version."""
    inner = getattr(env, "unwrapped", env)
    for obj in (inner, getattr(inner, "task", None), getattr(inner, "world", None)):
        value = getattr(obj, "renderer", None)
        if isinstance(value, str):
            return value
    try:
        from etn.sim import camera
    except ImportError:
        return "unknown"
    value = getattr(camera, "RENDERER", None)
    if isinstance(value, str):
        return value
    try:
        from importlib.metadata import version

        return f"etn.sim.camera/pybullet-{version('pybullet')}"
    except Exception:
        return "etn.sim.camera"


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


def run_episode(env, seed: int) -> dict[str, Any]:
    """Run the oracle on ``seed``; return the episode's arrays and facts (nothing is written).

    Returns a dict with ``color`` (T+1, H, W, 3), ``depth`` (T+1, H, W), ``pick``/``place``
    (T, 3), ``rewards`` (T,), ``total_reward``, ``n_steps``, ``terminated``, ``truncated``,
    ``oracle_gave_up``, ``max_steps``, ``bounds``, ``pixel_size``, ``renderer``, and
    ``reset_s``/``steps_s`` (wall-clock seconds of the reset and of all steps with the oracle).
    """
    inner = getattr(env, "unwrapped", env)
    max_steps = _max_steps(env)
    seed = int(seed)
    t0 = time.perf_counter()
    np.random.seed(seed)  # as Ravens: the scene and the oracle draw from the global RNG
    obs, _info = env.reset(seed=seed)
    t1 = time.perf_counter()
    colors, depths, picks, places, rewards = [], [], [], [], []
    terminated = truncated = gave_up = False
    for _ in range(max_steps):
        action = inner.oracle_action()
        if action is None:
            gave_up = True
            break
        colors.append(np.array(obs["color"], dtype=np.uint8, copy=True))
        depths.append(np.array(obs["depth"], dtype=np.float32, copy=True))
        picks.append(np.asarray(action["pick"], dtype=np.float64).reshape(3))
        places.append(np.asarray(action["place"], dtype=np.float64).reshape(3))
        obs, reward, terminated, truncated, _info = env.step(action)
        rewards.append(float(reward))
        if terminated or truncated:
            break
    t2 = time.perf_counter()
    colors.append(np.array(obs["color"], dtype=np.uint8, copy=True))
    depths.append(np.array(obs["depth"], dtype=np.float32, copy=True))
    rewards_arr = np.asarray(rewards, dtype=np.float32)
    bounds, pixel_size = _frame(obs)
    return {
        "seed": seed,
        "color": np.stack(colors),
        "depth": np.stack(depths),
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
        "renderer": _renderer(env),
        "reset_s": t1 - t0,
        "steps_s": t2 - t1,
    }


def _to_episode(result: dict, task: str, split: str) -> Episode:
    return Episode(
        color=result["color"], depth=result["depth"], pick=result["pick"], place=result["place"],
        rewards=result["rewards"], seed=result["seed"], task=task, split=split, bounds=result["bounds"],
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
        result = {k: v for k, v in result.items() if k not in ("color", "depth")}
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
        close = getattr(self.env, "close", None)
        if close is not None:
            close()


class _Pool:
    def __init__(self, task, split, factory, workers):
        if "forkserver" in multiprocessing.get_all_start_methods():
            # Workers fork from a clean server that has imported the simulator once (no
            # physics client exists there yet), so they start in a fraction of a spawn's time.
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(["etn.data.demos", "etn.env"])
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
    path = out / LEDGER_NAME
    tmp = out / f".{LEDGER_NAME}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(ledger, f, indent=1, sort_keys=True)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# --------------------------------------------------------------------------- generate
def generate(task: str, split: str, episodes: int, out: os.PathLike | str, workers: int = 1,
             progress: bool = True, env_factory: str | Callable = DEFAULT_ENV_FACTORY) -> dict:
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
        env_factory: ``"module:callable"`` (or a picklable callable) making an env from
            ``(task, split)``; the default builds ``etn.env.EtnEnv(task)``.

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
    first, step = split_seeds(split)
    episodes = int(episodes)
    workers = int(workers)
    if episodes < 0:
        raise ValueError(f"episodes must be >= 0, got {episodes}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if env_factory == DEFAULT_ENV_FACTORY:  # check the task before anything is written
        from etn.tasks.registry import make_task

        make_task(task)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DatasetError(out, "not a folder")
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with folder_lock(out, "`etn demos`"):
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
        n_stored, index = len(ds), ds.next_index()
        summary = {"out": str(out), "episodes": n_stored, "new": 0, "attempted": 0, "failed": 0,
                   "first_seed": -1, "last_seed": -1, "next_seed": next_seed, "seconds": 0.0,
                   "demos_per_s": 0.0, "workers": workers}
        if n_stored >= episodes:
            summary["seconds"] = time.perf_counter() - start
            return summary
        _write_ledger(out, ledger)

        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=episodes, initial=n_stored, unit="demo", desc=f"{task} {split}",
                       dynamic_ncols=True, smoothing=0.1)
        runner = _InProcess(task, split, env_factory) if workers == 1 else _Pool(task, split, env_factory, workers)
        pending: collections.deque = collections.deque()
        lookahead = 1 if workers == 1 else 2 * workers
        seed_to_submit = next_seed
        consecutive_failures = 0
        gen_start = time.perf_counter()
        try:
            while n_stored < episodes:
                # keep workers busy, but do not run far past what is still needed
                while len(pending) < min(lookahead, max(1, episodes - n_stored)):
                    pending.append((seed_to_submit, runner.submit(seed_to_submit)))
                    seed_to_submit += step
                seed, handle = pending.popleft()
                result = runner.result(handle)
                if "error" in result:
                    raise RuntimeError(f"{task} seed {seed} raised {result['error']}\n{result['traceback']}")
                summary["attempted"] += 1
                if summary["first_seed"] < 0:
                    summary["first_seed"] = seed
                summary["last_seed"] = seed
                if result["total_reward"] > SUCCESS_THRESHOLD:
                    save_episode(out / episode_filename(index, seed), _to_episode(result, task, split))
                    index += 1
                    n_stored += 1
                    summary["new"] += 1
                    consecutive_failures = 0
                    if bar is not None:
                        bar.update(1)
                else:
                    failed_seeds.append(seed)
                    summary["failed"] += 1
                    consecutive_failures += 1
                ledger["next_seed"] = seed + step
                _write_ledger(out, ledger)
                if bar is not None:
                    bar.set_postfix(seed=seed, failed=summary["failed"], refresh=False)
                if consecutive_failures >= MAX_CONSECUTIVE_FAILURES:
                    raise RuntimeError(f"{task}: the last {consecutive_failures} seeds all failed (up to seed "
                                       f"{seed}); is the task or its oracle broken?")
        finally:
            runner.close()
            if bar is not None:
                bar.close()
        elapsed = time.perf_counter() - gen_start
        summary.update(episodes=n_stored, next_seed=ledger["next_seed"], seconds=time.perf_counter() - start,
                       demos_per_s=summary["new"] / elapsed if elapsed > 0 else 0.0)
        return summary
