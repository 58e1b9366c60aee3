"""Convergence benchmark: success vs SGD steps (the paper's "faster convergence" figure).

For every task, number of demonstrations, agent and training seed, one run is
trained up to the largest step of ``steps``, stopping at each listed step to
write a checkpoint (``etn train``'s resume is bit-exact, so stopping changes
nothing), and each of those checkpoints is evaluated on the same unseen test
seeds (1, 3, 5, ...). No checkpoint is chosen, so nothing peeks at the test set:
the curve is the score *at* step k. Reported: mean and standard deviation over
the training seeds per step, and the training time to reach each step.

Finished points are kept in the run folder (``bench-converge.json``), so the
command can be re-run to extend a grid or to print it again without training.
This is a benchmark, not a test: a full grid takes hours on the CPU.

So that curves outlive their run folders, ``record_points`` appends points to a JSON-lines
file (``etn bench converge --record FILE``), one line per point::

    {"task", "demos", "agent", "seed", "step", "reward": % mean reward on the test seeds,
     "solved": % of them solved, "episodes", "train_seconds", "commit", "unet_head_input", "lr"}

and ``load_point_records`` reads them back for a table or a figure (``--from FILE``; older
lines may lack ``solved``). ``unet_head_input`` is written for agents with an equivariant U-Net
(``TrainConfig.unet_head_input``); an older line of such an agent without it was measured with
the "relu" head (``etn.agents.registry.recorded_unet_head``). ``lr`` is the run's Adam rate (an
older line without it: not kept). A point measured again (same task, demos, agent, seed, step,
commit, head and rate) is not appended twice.

Layout under ``root``::

    data/TASK-train/                     the demonstrations (generated if missing)
    runs/TASK-AGENT-Ndemos-sSEED[-lrR]/  one training run per (task, demos, agent, seed, Adam rate);
                                         "-lrR" only for a rate other than etn.config.DEFAULT_LR
        bench-converge.json              {step: {"reward", "solved", "episodes", "train_seconds"}}
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from etn.config import DEFAULT_LR, TrainConfig
from etn.bench.report import source_commit
from etn.io import atomic_write_text
from etn.run import score

POINTS_FILE = "bench-converge.json"


@dataclass(frozen=True)
class ConvergePoint:
    """The test score of one run's checkpoint at one SGD step."""

    task: str
    demos: int
    agent: str
    seed: int
    step: int
    reward: float  # mean total reward over the test episodes, in [0, 1]
    solved: float  # share of solved test episodes
    episodes: int
    train_seconds: float  # training wall time from step 0 to this step
    commit: str | None = None  # of the etn source that evaluated it (None: not kept, older runs)
    unet_head_input: str | None = None  # of the run's equivariant U-Nets (None: the agent has none)
    lr: float | None = None  # the run's Adam rate (None: not kept, older records)


def _load_points(run: Path) -> dict:
    try:
        return json.loads((run / POINTS_FILE).read_text())
    except (OSError, ValueError):
        return {}


def run_dir(root: Path, task: str, agent: str, demos: int, seed: int, lr: float = DEFAULT_LR) -> Path:
    """The run folder of one (task, agent, demos, seed) trained at Adam rate ``lr`` (module docstring):
    runs at another rate get their own folder, as in ``etn bench learn`` (``etn.bench.learn.lr_suffix``)."""
    from etn.bench.learn import lr_suffix

    return root / "runs" / f"{task}-{agent}-{demos}demos-s{seed}{lr_suffix(lr)}"


def _check_same_rate(out: Path, lr: float) -> None:
    """``ValueError`` when ``out`` holds a run trained at another Adam rate than ``lr`` (a folder made
    before rates went into folder names), rather than its points passing for this rate's."""
    from etn.run import config_path

    if config_path(out).exists() and (saved := TrainConfig.load(config_path(out)).lr) != lr:
        raise ValueError(f"{out} holds a run trained at lr {saved:g}, not {lr:g}; use another --root, or --lr {saved:g}")


def run(
    tasks: list[str],
    demos: list[int],
    agents: list[str],
    steps: list[int],
    seeds: list[int],
    test_episodes: int = 100,
    root: str | Path = "bench-converge",
    size: str = "lite",
    lr: float | None = None,
    batch_size: int = 1,
    device: str = "auto",
    workers: int = 1,
    progress: bool = True,
    place_border: str = TrainConfig.place_border,
    unet_head_input: str = TrainConfig.unet_head_input,
) -> list[ConvergePoint]:
    """Train and evaluate the grid; returns every point (cached ones included). ``place_border``,
    ``unet_head_input``: those ``TrainConfig`` fields of every run; ``lr``: Adam's rate of every
    run (None: each agent's own, ``AgentSpec.lr``)."""
    from etn.agents.registry import recorded_unet_head, spec
    from etn.bench.learn import ensure_demos
    from etn.evaluate import evaluate_agent
    from etn.policy import load_agent
    from etn.train import check_same_networks, train

    steps = sorted(set(steps))
    if not steps or steps[0] < 1:
        raise ValueError(f"steps must be positive SGD step counts, got {steps}")
    root = Path(root)
    rates = {agent: spec(agent).lr if lr is None else lr for agent in agents}  # a ValueError naming the agents
    for task in tasks:  # before any demonstration is made
        for n in demos:
            for agent in agents:
                for seed in seeds:
                    _check_same_rate(run_dir(root, task, agent, n, seed, rates[agent]), rates[agent])
    points: list[ConvergePoint] = []
    for task in tasks:
        data = ensure_demos(task, max(demos), root / "data", workers=workers)
        for n in demos:
            for agent in agents:
                for seed in seeds:
                    out = run_dir(root, task, agent, n, seed, rates[agent])
                    fields = TrainConfig(task=task, data=str(data), out=str(out), place_border=place_border,
                                         unet_head_input=unet_head_input).model_fields()
                    check_same_networks(out, agent, fields)  # its stored points are reused below
                    stored = _load_points(out)
                    for step in steps:
                        key = str(step)
                        rec = stored.get(key)
                        if rec is None or rec.get("episodes") != test_episodes:
                            if rec is not None:  # re-evaluated with another number of episodes
                                elapsed = float(rec["train_seconds"])
                            else:
                                config = TrainConfig(
                                    task=task, data=str(data), out=str(out), agent=agent, size=size, demos=n,
                                    steps=step, batch_size=batch_size, lr=rates[agent], seed=seed, device=device,
                                    save_every=step, place_border=place_border, unet_head_input=unet_head_input,
                                )
                                elapsed = train(config, progress=progress)["train_seconds"]  # from step 0
                            net, coder, _, ckpt_step = load_agent(out, str(step), device)
                            if ckpt_step != step:
                                raise RuntimeError(f"{out}: checkpoint for step {step} says {ckpt_step}")
                            test = evaluate_agent(net, coder, task, test_episodes,
                                                  next(net.parameters()).device.type, progress=progress)
                            rec = {"reward": test["mean_reward"], "solved": test["solved"],
                                   "episodes": test_episodes, "train_seconds": elapsed, "commit": source_commit()}
                            stored[key] = rec
                            atomic_write_text(out / POINTS_FILE, json.dumps(stored, indent=1, sort_keys=True))
                        points.append(ConvergePoint(task, n, agent, seed, step, float(rec["reward"]),
                                                    float(rec["solved"]), int(rec["episodes"]),
                                                    float(rec["train_seconds"]), rec.get("commit"),
                                                    recorded_unet_head(agent, unet_head_input), rates[agent]))
                    print_table(points)
    return points


def stored_points(root: str | Path) -> list[ConvergePoint]:
    """Every point already measured under ``root`` (no training, no evaluation); ``ValueError`` when
    one curve's run folders were trained at two rates (``check_one_training_per_curve``)."""
    from etn.agents.registry import recorded_unet_head

    points = []
    for out in sorted((Path(root) / "runs").glob("*/")):
        stored = _load_points(out)
        if not stored:
            continue
        from etn.run import config_path

        config = TrainConfig.load(config_path(out))
        for key, rec in sorted(stored.items(), key=lambda kv: int(kv[0])):
            points.append(ConvergePoint(config.task, config.demos, config.agent, config.seed, int(key),
                                        float(rec["reward"]), float(rec["solved"]), int(rec["episodes"]),
                                        float(rec["train_seconds"]), rec.get("commit"),
                                        recorded_unet_head(config.agent, config.unet_head_input), config.lr))
    check_one_training_per_curve(points, str(root))
    return points


_POINT_KEY = ("task", "demos", "agent", "seed", "step", "commit", "unet_head_input", "lr")


def point_record(p: ConvergePoint) -> dict:
    """``p`` as a record line (module docstring): reward and solved in %, rounded to 0.1."""
    rec = {"task": p.task, "demos": p.demos, "agent": p.agent, "seed": p.seed, "step": p.step,
           "reward": round(100 * p.reward, 1), "episodes": p.episodes, "train_seconds": round(p.train_seconds, 1),
           "commit": p.commit}
    if p.unet_head_input is not None:
        rec["unet_head_input"] = p.unet_head_input
    if p.lr is not None:
        rec["lr"] = p.lr
    if not math.isnan(p.solved):
        rec["solved"] = round(100 * p.solved, 1)
    return rec


def record_points(path: str | Path, points: list[ConvergePoint]) -> int:
    """Append to ``path`` the points it does not hold yet (by task, demos, agent, seed, step, commit,
    head and rate); returns how many were appended."""
    from etn.io import append_json_line

    have = set()
    if Path(path).exists():
        have = {_line_key(rec) for _, rec in _point_lines(path)}
    added = 0
    for p in points:
        rec = point_record(p)
        key = _line_key(rec)
        if key not in have:
            append_json_line(path, rec)
            have.add(key)
            added += 1
    return added


def _line_key(rec: dict) -> tuple:
    """A record line's identity (``_POINT_KEY``), its head as ``recorded_unet_head`` reads it."""
    from etn.agents.registry import recorded_unet_head

    return tuple(recorded_unet_head(rec["agent"], rec.get(k)) if k == "unet_head_input" else rec.get(k)
                 for k in _POINT_KEY)


def _point_lines(path: str | Path) -> list[tuple[int, dict]]:
    from etn.io import read_json_lines

    lines = read_json_lines(path, "convergence points")
    need = ("task", "demos", "agent", "seed", "step", "reward", "episodes", "train_seconds")
    for number, rec in lines:
        if not isinstance(rec, dict) or any(k not in rec for k in need):
            raise ValueError(f"{path}:{number}: a convergence point needs the fields {', '.join(need)}")
    return lines


def check_one_training_per_curve(points, where: str) -> None:
    """``ValueError`` when the points of one curve (task, demos, agent) were measured with several
    U-Net heads, or trained at several known Adam rates: a mean over them would mix two networks
    or two trainings. ``where`` (a file or a --root) starts the message."""
    heads: dict[tuple, set] = {}
    rates: dict[tuple, set] = {}
    for p in points:
        heads.setdefault((p.task, p.demos, p.agent), set()).add(p.unet_head_input)
        if p.lr is not None:
            rates.setdefault((p.task, p.demos, p.agent), set()).add(p.lr)
    for (task, n, agent), found in heads.items():
        if len(found) > 1:
            raise ValueError(f"{where}: the points of {task} / {n} demos / {agent} were measured with the U-Net "
                             f"heads {', '.join(sorted(found))}; choose one (--unet-head-input or --commits)")
    for (task, n, agent), found in rates.items():
        if len(found) > 1:
            raise ValueError(f"{where}: the points of {task} / {n} demos / {agent} were trained at the Adam rates "
                             f"{', '.join(f'{r:g}' for r in sorted(found))}; choose one (--commits, or one rate per --root)")


def load_point_records(path: str | Path, tasks=None, demos=None, agents=None, commits=None,
                       heads=None) -> list[ConvergePoint]:
    """The points of a ``record_points`` file whose task, demos, agent, commit and U-Net head
    (``etn.agents.registry.recorded_unet_head``; agents without one pass any ``heads``) are in
    the given lists (None: any). Where one (task, demos, agent, seed, step) was recorded at
    several of the kept commits, the last line counts, so a seed is never counted twice in a
    mean; a curve whose kept points were measured with several heads, or at several recorded Adam
    rates, is refused (ValueError), since its mean would mix two networks or two trainings.
    The points come in the order of the given lists (tasks, then demos, then agents; the file's
    order where a list is None), then by seed and step, so the tables list the agents as asked."""
    from etn.agents.registry import recorded_unet_head

    by_key: dict[tuple, ConvergePoint] = {}
    for _, rec in _point_lines(path):
        head = recorded_unet_head(rec["agent"], rec.get("unet_head_input"))
        if ((tasks is not None and rec["task"] not in tasks) or (demos is not None and rec["demos"] not in demos)
                or (agents is not None and rec["agent"] not in agents)
                or (commits is not None and rec.get("commit") not in commits)
                or (heads is not None and head is not None and head not in heads)):
            continue
        p = ConvergePoint(rec["task"], int(rec["demos"]), rec["agent"], int(rec["seed"]), int(rec["step"]),
                          rec["reward"] / 100, rec["solved"] / 100 if "solved" in rec else math.nan,
                          int(rec["episodes"]), float(rec["train_seconds"]), rec.get("commit"), head,
                          rec.get("lr"))
        key = (p.task, p.demos, p.agent, p.seed, p.step, head)
        by_key.pop(key, None)
        by_key[key] = p
    check_one_training_per_curve(by_key.values(), str(path))
    points = list(by_key.values())

    def rank(values, value):
        return 0 if values is None else list(values).index(value)

    return sorted(points, key=lambda p: (rank(tasks, p.task), rank(demos, p.demos), rank(agents, p.agent),
                                         p.seed, p.step))


def summarize(points: list[ConvergePoint]) -> dict:
    """{(task, demos, agent): {step: (mean, std, n_seeds, mean train seconds)}} (rewards in [0, 1])."""
    groups: dict = {}
    for p in points:
        groups.setdefault((p.task, p.demos, p.agent), {}).setdefault(p.step, []).append(p)
    out = {}
    for key, by_step in groups.items():
        out[key] = {}
        for step, ps in sorted(by_step.items()):
            r = [p.reward for p in ps]
            mean = sum(r) / len(r)
            std = math.sqrt(sum((x - mean) ** 2 for x in r) / len(r))
            out[key][step] = (mean, std, len(r), sum(p.train_seconds for p in ps) / len(ps))
    return out


@dataclass(frozen=True)
class BestPoint:
    """A curve's best step (the paper's protocol: the highest test score over the evaluated
    checkpoints, ties to the earliest) and its score at a fixed step; rewards are means over
    the training seeds, in [0, 1]."""

    task: str
    demos: int
    agent: str
    best: float
    best_step: int
    at_step: int
    at: float | None  # None: that step was not evaluated


def points_up_to(points: list[ConvergePoint], step: int) -> list[ConvergePoint]:
    """The points at SGD steps <= ``step``: one step budget for every curve of a table, so a
    curve measured further than the others does not get a later best (ValueError if none)."""
    kept = [p for p in points if p.step <= step]
    if not kept:
        raise ValueError(f"no points at or before step {step}")
    return kept


def best_points(points: list[ConvergePoint], at_step: int | None = None) -> list[BestPoint]:
    """One ``BestPoint`` per (task, demos, agent); ``at_step``: default the largest step evaluated."""
    out = []
    for (task, n, agent), by_step in summarize(points).items():
        fixed = max(by_step) if at_step is None else at_step
        best_step = max(sorted(by_step), key=lambda s: score(by_step[s][0]))  # max keeps the first (earliest) tie
        at = by_step[fixed][0] if fixed in by_step else None
        out.append(BestPoint(task, n, agent, by_step[best_step][0], best_step, fixed, at))
    return out


def print_best_table(points: list[ConvergePoint], at_step: int | None = None) -> list[BestPoint]:
    """The layout of the paper's group-size table: best success, its step, success at a fixed
    step, beside the published values where the paper has them (``paper.group_size_value``;
    the paper's fixed step is 1000, its evaluations every 1000 steps)."""
    from rich.console import Console
    from rich.table import Table

    from etn.bench.paper import group_size_value

    rows = best_points(points, at_step)
    table = Table(title="Best success over the evaluated steps (mean over training seeds, %), its step, "
                        "and the success at a fixed step; paper: best / step / at 1k steps")
    for name in ("task", "demos", "agent", "best", "best at step", "fixed step", "at fixed step", "paper"):
        table.add_column(name, justify="right" if name not in ("task", "agent") else "left")
    for r in rows:
        paper = group_size_value(r.task, r.agent, r.demos)
        table.add_row(r.task, str(r.demos), r.agent, f"{100 * r.best:.1f}", str(r.best_step), str(r.at_step),
                      "" if r.at is None else f"{100 * r.at:.1f}",
                      "" if paper is None else f"{paper[0]:g} / {paper[1] // 1000}k / {paper[2]:g}")
    console = Console()
    if not console.is_terminal:
        console = Console(width=170)
    console.print(table)
    return rows


def print_table(points: list[ConvergePoint]) -> None:
    """Rows: task / demos / agent; columns: SGD steps; entries: mean ± std success (%) over seeds."""
    from rich.console import Console
    from rich.table import Table

    summary = summarize(points)
    steps = sorted({p.step for p in points})
    table = Table(title="Success (mean reward on unseen test seeds, %, mean ± std over training seeds) vs SGD steps")
    for name in ("task", "demos", "agent", "seeds"):  # seeds: the most any step has
        table.add_column(name)
    for s in steps:
        table.add_column(f"{s}", justify="right")
    for (task, n, agent), by_step in summary.items():
        seeds = max(v[2] for v in by_step.values())
        row = [task, str(n), agent, str(seeds)]
        for s in steps:
            v = by_step.get(s)
            if v is None:
                row.append("")
            else:
                n_note = "" if v[2] == seeds else f", {v[2]} seed{'s' if v[2] > 1 else ''}"
                row.append(f"{100 * v[0]:.1f} ± {100 * v[1]:.1f}\n({v[3]:.0f} s{n_note})")
        table.add_row(*row)
    console = Console()
    if not console.is_terminal:  # a pipe or a file: do not squeeze the table to 80 columns
        console = Console(width=170)
    console.print(table)


def plot(points: list[ConvergePoint], out: str | Path) -> Path:
    """One panel per (task, demos), success vs SGD steps, one line per agent (mean ± std band), each
    agent in the same colour in every panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from etn.viz.plots import save_png

    summary = summarize(points)
    panels = sorted({(t, n) for t, n, _ in summary})
    if not panels:
        raise ValueError("no convergence points to plot")
    agents = sorted({agent for _, _, agent in summary})  # one colour per agent in every panel
    colours = {agent: f"C{i % 10}" for i, agent in enumerate(agents)}
    fig, axes = plt.subplots(len(panels), 1, figsize=(6, 3.2 * len(panels)), dpi=120, squeeze=False)
    for ax, (task, n) in zip(axes[:, 0], panels):
        for (t, d, agent), by_step in sorted(summary.items()):
            if (t, d) != (task, n):
                continue
            xs = sorted(by_step)
            mean = [100 * by_step[x][0] for x in xs]
            std = [100 * by_step[x][1] for x in xs]
            seeds = max(by_step[x][2] for x in xs)
            ax.plot(xs, mean, marker="o", color=colours[agent], label=f"{agent} ({seeds} seed{'s' if seeds > 1 else ''})")
            ax.fill_between(xs, [max(0.0, m - s) for m, s in zip(mean, std)], [min(100.0, m + s) for m, s in zip(mean, std)],
                            color=colours[agent], alpha=0.2)
        ax.set_title(f"{task}, {n} demo{'s' if n > 1 else ''}")
        ax.set_xscale("log")
        ax.set_xlabel("SGD steps")
        ax.set_ylabel("success (%)")
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return save_png(fig, out)
