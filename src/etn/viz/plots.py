"""Plots of learning curves (the paper's "faster convergence" figure)."""

from __future__ import annotations

from pathlib import Path

from etn.run import METRICS_NAME, eval_curve


def save_png(fig, out: str | Path) -> Path:
    """Write matplotlib figure ``fig`` to ``out`` as PNG (its folder created), close it; returns ``out``."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    plt.close(fig)
    return out


def plot_curves(runs: list[str | Path], out: str | Path) -> int:
    """Mean validation reward (``etn train --eval-every``) vs SGD steps, one line per run; returns the points drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    points = 0
    for run in runs:
        curve = eval_curve(run)
        if not curve:
            raise ValueError(f"{run} has no evaluations in {METRICS_NAME} (train with --eval-every)")
        steps, rewards = zip(*curve)
        ax.plot(steps, [100 * r for r in rewards], marker="o", label=Path(run).name)
        points += len(curve)
    ax.set_xlabel("SGD steps")
    ax.set_ylabel("success rate (mean reward, %)")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_png(fig, out)
    return points
