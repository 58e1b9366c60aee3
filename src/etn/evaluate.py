"""Rollouts of a policy on unseen test seeds (odd, as in Ravens) and their scores.

The score of an episode is its total reward in [0, 1] with partial credit (the
paper's "success rate" averages it over episodes, in percent); an episode is
"solved" when the total exceeds 0.99. Each episode runs at most the task's
``max_steps`` actions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm



def odd_seeds(episodes: int, start: int = 1) -> list[int]:
    """The first ``episodes`` odd seeds from ``start`` (test seeds from 1, validation seeds from 10001)."""
    start = start if start % 2 == 1 else start + 1
    return [start + 2 * i for i in range(episodes)]


def evaluate_agent(
    agent,
    coder,
    task: str,
    episodes: int,
    device: str = "cpu",
    progress: bool = True,
    seed_start: int = 1,
    frames: list | None = None,
) -> dict:
    """Mean total reward and share of solved episodes over ``episodes`` test seeds.

    If ``frames`` is a list, the colour heightmap of every observation is appended
    to it (for videos).
    """
    from etn.env import EtnEnv
    from etn.policy import Policy

    # The same decision path a robot uses: validate the observation, preprocess, act, decode.
    policy = Policy(agent, coder, config=None, device=device)
    env = EtnEnv(task, split="test")  # held-out objects where the task has them (assembling-kits)
    totals, failures = [], 0
    seeds = odd_seeds(episodes, seed_start)
    bar = tqdm(seeds, disable=not progress, desc=f"evaluate {task}", unit="ep", dynamic_ncols=True)
    try:
        for seed in bar:
            obs, info = env.reset(seed=seed)
            total = 0.0
            for _ in range(env.max_steps):
                if frames is not None:
                    frames.append(obs["color"].copy())
                action = policy.act(obs)
                obs, reward, terminated, truncated, info = env.step(action)
                total += float(reward)
                if info.get("failure"):
                    failures += 1
                if terminated or truncated:
                    break
            if frames is not None:
                frames.append(obs["color"].copy())
            totals.append(total)
            bar.set_postfix(mean=f"{np.mean(totals):.3f}")
    finally:
        env.close()
    totals_arr = np.asarray(totals)
    return {
        "episodes": len(totals),
        "mean_reward": float(totals_arr.mean()) if len(totals) else 0.0,
        "solved": float(np.mean(totals_arr > 0.99)) if len(totals) else 0.0,
        "motion_failures": failures,
        "rewards": totals,
        "seeds": seeds,
    }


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
