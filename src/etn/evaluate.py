"""Rollouts of a policy on unseen test seeds (odd, as in Ravens) and their scores.

The score of an episode is its total reward in [0, 1] with partial credit (the
paper's "success rate" averages it over episodes, in percent); an episode is
"solved" when the total exceeds 0.99. Each episode runs at most the task's
``max_steps`` actions.

Every episode acts through ``etn.policy.Policy`` (the object a robot calls) and
depends only on its seed and the policy's parameters, so an evaluation can be
split across processes: ``workers=N`` plays the seeds in N spawned processes,
each with its own simulator and its own copy of the policy (rebuilt from the
run's config and the agent's current parameters, one torch thread each), and
returns the same per-episode rewards, in seed order, as the serial run.
"""

from __future__ import annotations

import os
import time
import traceback
from pathlib import Path

import numpy as np
from tqdm import tqdm

from etn import threads


def odd_seeds(episodes: int, start: int = 1) -> list[int]:
    """The first ``episodes`` odd seeds from ``start`` (test seeds from 1, validation seeds from 10001)."""
    start = start if start % 2 == 1 else start + 1
    return [start + 2 * i for i in range(episodes)]


def run_episode(policy, env, seed: int, frames: list | None = None) -> tuple[float, int]:
    """Play test seed ``seed`` with ``policy`` in ``env``: (total reward, motion failures).

    The policy gets each observation with the env's ground-truth state ``info["state"]`` as
    ``obs["state"]`` where the task reports one (the GT-state policies read it, the others
    ignore it). The colour heightmap of every observation is appended to ``frames`` if it is a list.
    """
    obs, info = env.reset(seed=seed)
    total, failures = 0.0, 0
    for _ in range(env.max_steps):
        if frames is not None:
            frames.append(obs["color"].copy())
        action = policy.act(obs if "state" not in info else {**obs, "state": info["state"]})
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        if info.get("failure"):
            failures += 1
        if terminated or truncated:
            break
    if frames is not None:
        frames.append(obs["color"].copy())
    return total, failures


def evaluate_agent(
    agent,
    coder,
    task: str,
    episodes: int,
    device: str = "cpu",
    progress: bool = True,
    seed_start: int = 1,
    frames: list | None = None,
    workers: int = 1,
    config=None,
) -> dict:
    """Mean total reward and share of solved episodes over ``episodes`` test seeds.

    If ``frames`` is a list, the colour heightmap of every observation is appended
    to it (for videos), episode after episode in seed order.

    ``workers > 1`` plays the episodes in that many spawned processes (see the module
    docstring); it needs ``config``, the run's ``TrainConfig``, to rebuild the networks
    there. The per-episode ``rewards`` are those of the serial run. The result has
    ``episodes``, ``mean_reward``, ``solved``, ``motion_failures``, ``rewards`` and
    ``seeds`` (in seed order), ``workers`` and ``seconds`` (wall time of the rollouts,
    the workers' start included).

    Raises:
        ValueError: ``workers`` < 1, or ``workers`` > 1 without ``config``.
        RuntimeError: a worker failed (its error and traceback) or died.
    """
    workers = int(workers)
    if workers < 1:
        raise ValueError(f"evaluation workers must be >= 1, got {workers}")
    seeds = odd_seeds(episodes, seed_start)
    workers = min(workers, len(seeds)) or 1
    t0 = time.perf_counter()
    bar = tqdm(total=len(seeds), disable=not progress, desc=f"evaluate {task}", unit="ep", dynamic_ncols=True)
    try:
        if workers == 1:
            episodes_out = _serial(agent, coder, task, seeds, device, bar, frames is not None)
        else:
            if config is None:
                raise ValueError("parallel evaluation (workers > 1) needs the run's config to rebuild the policy "
                                 "in each worker")
            episodes_out = _parallel(agent, config, task, seeds, device, workers, bar, frames is not None)
    finally:
        bar.close()
    totals = [e["total"] for e in episodes_out]
    if frames is not None:
        for e in episodes_out:
            frames.extend(e["frames"])
    totals_arr = np.asarray(totals)
    return {
        "episodes": len(totals),
        "mean_reward": float(totals_arr.mean()) if len(totals) else 0.0,
        "solved": float(np.mean(totals_arr > 0.99)) if len(totals) else 0.0,
        "motion_failures": sum(e["failures"] for e in episodes_out),
        "rewards": totals,
        "seeds": seeds,
        "workers": workers,
        "seconds": time.perf_counter() - t0,
    }


def _episode(policy, env, seed: int, keep_frames: bool) -> dict:
    frames = [] if keep_frames else None
    total, failures = run_episode(policy, env, seed, frames)
    return {"seed": seed, "total": total, "failures": failures, "frames": frames}


def _serial(agent, coder, task, seeds, device, bar, keep_frames) -> list[dict]:
    from etn.env import EtnEnv
    from etn.policy import Policy

    # The same decision path a robot uses: validate the observation, preprocess, act, decode.
    policy = Policy(agent, coder, config=None, device=device)
    env = EtnEnv(task, split="test")  # held-out objects where the task has them (assembling-kits)
    out = []
    try:
        for seed in seeds:
            threads.adapt()  # etn.threads: the torch threads follow the cores other processes leave free
            out.append(_episode(policy, env, seed, keep_frames))
            bar.update(1)
            bar.set_postfix(mean=f"{np.mean([e['total'] for e in out]):.3f}")
    finally:
        env.close()
    return out


# --------------------------------------------------------------------------- workers
_WORKER = None  # (policy, env) of this worker process
_WORKER_INIT_ERROR = None


def _init_worker(task: str, config: dict, state: bytes, device: str) -> None:
    """Build this worker's policy (networks from ``config``, parameters from ``state``) and env.

    A failure is kept and reported by the worker's first episode (with its traceback).
    """
    global _WORKER, _WORKER_INIT_ERROR
    os.environ["OMP_NUM_THREADS"] = "1"  # before torch is imported in this process
    try:
        import torch
        from safetensors.torch import load as load_tensors

        from etn.agents.registry import build_agent
        from etn.config import TrainConfig
        from etn.env import EtnEnv
        from etn.policy import Policy

        torch.set_num_threads(1)
        agent, coder = build_agent(TrainConfig.from_dict(config))
        agent.load_learnable_state_dict(load_tensors(state))
        _WORKER = (Policy(agent, coder, config=None, device=device), EtnEnv(task, split="test"))
    except Exception as err:
        _WORKER_INIT_ERROR = f"{type(err).__name__} while starting the worker: {err}\n{traceback.format_exc()}"


def _worker_episode(seed: int, keep_frames: bool) -> dict:
    if _WORKER_INIT_ERROR is not None:
        raise RuntimeError(_WORKER_INIT_ERROR)
    policy, env = _WORKER
    try:
        return _episode(policy, env, seed, keep_frames)
    except Exception as err:  # re-raised in the main process with the seed and the worker's traceback
        raise RuntimeError(f"seed {seed}: {type(err).__name__}: {err}\n{traceback.format_exc()}") from None


def _parallel(agent, config, task, seeds, device, workers, bar, keep_frames) -> list[dict]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    from safetensors.torch import save as save_tensors

    from etn.checkpoint import learnable_state

    state = save_tensors(learnable_state(agent))
    by_seed = {}
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker, initargs=(task, config.to_dict(), state, device))
    try:
        futures = [pool.submit(_worker_episode, seed, keep_frames) for seed in seeds]
        for future in as_completed(futures):
            try:
                episode = future.result()
            except BrokenProcessPool as err:
                raise RuntimeError(f"an evaluation worker of {task} died ({err}); no result for "
                                   f"{len(seeds) - len(by_seed)} of {len(seeds)} episodes") from None
            except RuntimeError as err:
                message, _, trace = str(err).partition("\n")
                raise RuntimeError(f"an evaluation worker of {task} failed: {message}\n{trace}") from None
            by_seed[episode["seed"]] = episode
            bar.update(1)
            bar.set_postfix(mean=f"{np.mean([e['total'] for e in by_seed.values()]):.3f}")
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return [by_seed[seed] for seed in seeds]


def write_video(frames: list, path: str | Path, fps: int = 2) -> Path:
    """Write colour heightmaps as a GIF or MP4 (by suffix)."""
    import imageio.v2 as imageio

    path = Path(path)
    if path.suffix.lower() not in (".gif", ".mp4"):
        raise ValueError(f"video must be a .gif or .mp4 file, got {path.name}")
    big = [np.kron(f, np.ones((2, 2, 1), dtype=np.uint8)) for f in frames]
    if path.suffix.lower() == ".gif":
        imageio.mimsave(path, big, duration=1.0 / fps, loop=0)
    else:  # pragma: no cover - needs an ffmpeg plugin
        imageio.mimsave(path, big, fps=fps)
    return path
