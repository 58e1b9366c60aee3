"""Simulator benchmark: how fast the oracle's episodes run, and how well the oracle does.

``run`` makes one environment (its start-up is timed apart), then plays the oracle on
``episodes`` test seeds ``seed_start, seed_start + 2, ...`` exactly as the demonstration
generator does (``etn.data.demos.run_episode``): ``reset(seed)`` then ``oracle_action ->
step`` up to ``max_steps``. Episode time is the reset plus all steps (the oracle's
decisions included); nothing is written to disk.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from etn.data.demos import DEFAULT_ENV_FACTORY, SUCCESS_THRESHOLD, format_summary, resolve_factory, run_episode

__all__ = ["run", "print_result", "format_summary"]


def run(task: str = "block-insertion", episodes: int = 20, seed_start: int = 1, seed_step: int = 2,
        env_factory: str | Callable = DEFAULT_ENV_FACTORY) -> dict:
    """Time ``episodes`` oracle episodes of ``task`` on seeds ``seed_start, seed_start + seed_step, ...``.

    Returns a dict of scalars plus two lists (``seeds``, ``rewards``)::

        {"task": "block-insertion", "episodes": 20, "seed_start": 1,
         "episodes_per_s": 2.1,      # episodes / (sum of episode seconds)
         "mean_episode_s": 0.47,     # reset + all steps, per episode
         "mean_reset_s": 0.2, "mean_step_s": 0.27,   # per reset, per action (oracle included)
         "mean_reward": 1.0, "success_rate": 1.0,    # success: total reward > 0.99
         "mean_steps": 1.0, "env_init_s": 0.3, "wall_s": 9.7,
         "seeds": [...], "rewards": [...]}

    ``format_summary({k: v for k, v in result.items() if not isinstance(v, list)})`` gives the
    one line ``task=block-insertion episodes=20 seed_start=1 episodes_per_s=2.1 ...``.
    """
    episodes = int(episodes)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    wall0 = time.perf_counter()
    t0 = time.perf_counter()
    env = resolve_factory(env_factory)(task, "test" if seed_start % 2 else "train")
    env_init_s = time.perf_counter() - t0
    seeds = [int(seed_start) + k * int(seed_step) for k in range(episodes)]
    rewards, steps, reset_s, steps_s = [], [], [], []
    try:
        for seed in seeds:
            result = run_episode(env, seed)
            rewards.append(result["total_reward"])
            steps.append(result["n_steps"])
            reset_s.append(result["reset_s"])
            steps_s.append(result["steps_s"])
    finally:
        close = getattr(env, "close", None)
        if close is not None:
            close()
    episode_s = np.add(reset_s, steps_s)
    total_steps = int(np.sum(steps))
    return {
        "task": task,
        "episodes": episodes,
        "seed_start": int(seed_start),
        "episodes_per_s": float(episodes / episode_s.sum()) if episode_s.sum() > 0 else float("inf"),
        "mean_episode_s": float(episode_s.mean()),
        "mean_reset_s": float(np.mean(reset_s)),
        "mean_step_s": float(np.sum(steps_s) / total_steps) if total_steps else 0.0,
        "mean_reward": float(np.mean(rewards)),
        "success_rate": float(np.mean(np.asarray(rewards) > SUCCESS_THRESHOLD)),
        "mean_steps": float(np.mean(steps)),
        "env_init_s": float(env_init_s),
        "wall_s": float(time.perf_counter() - wall0),
        "seeds": seeds,
        "rewards": [float(r) for r in rewards],
    }


def print_result(result: dict, console=None) -> None:
    """Print ``run``'s result as a rich table."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    seeds = result.get("seeds") or []
    seed_text = f"{seeds[0]}..{seeds[-1]} step {seeds[1] - seeds[0]}" if len(seeds) > 1 else str(seeds)
    table = Table(title=f"oracle on {result['task']}", caption=f"{result['episodes']} episodes, seeds {seed_text}")
    table.add_column("metric")
    table.add_column("value", justify="right")
    rows = [
        ("episodes / s", f"{result['episodes_per_s']:.3g}"),
        ("seconds / episode (reset + steps)", f"{result['mean_episode_s']:.3g}"),
        ("seconds / reset", f"{result['mean_reset_s']:.3g}"),
        ("seconds / step (oracle included)", f"{result['mean_step_s']:.3g}"),
        ("mean steps", f"{result['mean_steps']:.3g}"),
        ("mean oracle reward", f"{result['mean_reward']:.3f}"),
        ("success rate (reward > 0.99)", f"{result['success_rate']:.1%}"),
        ("environment start-up (s)", f"{result['env_init_s']:.3g}"),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
