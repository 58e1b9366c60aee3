"""Learning-benchmark records: one JSON line per finished cell, and the report built from them.

A *record* is what a finished ``etn bench learn`` cell measured, with the settings needed to
say how (so a results table can be rebuilt from it long after the run folders are gone)::

    {"task", "agent", "demos", "steps", "batch_size", "lr", "size", "seed",
     "test_reward": % (mean reward of the chosen checkpoint on the test seeds),
     "test_solved": % (share of solved test episodes), "test_episodes",
     "best_step" (chosen by validation), "validation": {"STEP": % mean reward, ...},
     "train_minutes" (training wall time of the call that finished the cell: a resumed cell's
     last part only; not a speed measurement where other jobs shared the machine),
     "commit" (of the etn source that ran it, "-dirty" if it had changes)}

Records are appended to a JSON-lines file (``append_record``: one ``write`` of one line in
append mode, so two benchmarks side by side can share a file). ``load_records`` reads it
back; where a cell was measured more than once (same task, agent, demos, steps, batch size,
learning rate, size and seed) the last line counts. Older files may lack the settings fields
added later (``lr``, ``size``, ``seed``, ``test_solved``, ``train_minutes``); they read as None.

``markdown`` renders records in the layout of the paper's Table 1 with the published value
beside ours (``etn.bench.paper``); ``plot`` draws ours against the paper's, one panel per
number of demonstrations; ``plot_curves`` the validation curves, agents side by side (the layout
of the paper's ablation figure).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from etn.bench.paper import SOURCES, paper_value, task_order

REQUIRED = ("task", "agent", "demos", "steps", "test_reward", "test_episodes", "best_step")
#: place_border is written only when a cell's differs from ``TrainConfig.place_border`` (None: the default);
#: unet_head_input for every agent with an equivariant U-Net (None: "relu", every record before the field)
OPTIONAL = ("batch_size", "lr", "size", "seed", "test_solved", "validation", "train_minutes", "commit",
            "place_border", "unet_head_input")
#: The fields that say which measurement a record is (a later record with the same ones replaces it).
IDENTITY = ("task", "agent", "demos", "steps", "batch_size", "lr", "size", "seed", "place_border",
            "unet_head_input")


def source_commit() -> str | None:
    """The git commit of the etn source tree this process imports (``-dirty`` if it has changes), or None.

    None when etn is not run from a git checkout (an installed wheel) or git is missing.
    """
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return None
        status = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", str(here.parent)],
                                capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("-dirty" if status.stdout.strip() else "")


def append_record(path: str | Path, record: dict) -> None:
    """Append ``record`` as one JSON line to ``path`` (``etn.io.append_json_line``: concurrent
    writers do not interleave, a crash leaves at most a cut-short last line, skipped on reading)."""
    from etn.io import append_json_line

    missing = [k for k in REQUIRED if k not in record]
    if missing:
        raise ValueError(f"a learn record needs {', '.join(missing)}")
    append_json_line(path, record)


def has_record(path: str | Path, record: dict) -> bool:
    """Whether ``path`` exists and already holds this measurement with this result."""
    if not Path(path).exists():
        return False
    key = tuple(record.get(k) for k in IDENTITY)
    return any(tuple(r[k] for k in IDENTITY) == key and r["test_reward"] == record["test_reward"]
               and r["best_step"] == record["best_step"] for r in load_records(path))


def load_records(path: str | Path) -> list[dict]:
    """The records of ``path``, the last one of each measurement, in file order.

    ``ValueError`` naming the file and line for a line that is not a record (bad JSON, or
    a required field missing); a last line cut short by a crash is skipped with a warning.
    """
    from etn.io import read_json_lines

    by_key: dict[tuple, dict] = {}
    for number, record in read_json_lines(path, "learn records"):
        if not isinstance(record, dict) or any(k not in record for k in REQUIRED):
            raise ValueError(f"{path}:{number}: a learn record needs the fields {', '.join(REQUIRED)}")
        for k in OPTIONAL:
            record.setdefault(k, None)
        key = tuple(record[k] for k in IDENTITY)
        by_key.pop(key, None)  # re-insert: the last measurement keeps its place at the end
        by_key[key] = record
    return list(by_key.values())


def select(records: list[dict], tasks=None, agents=None, demos=None) -> list[dict]:
    """The records whose task, agent and number of demos are in the given lists (None: any)."""
    return [r for r in records
            if (tasks is None or r["task"] in tasks) and (agents is None or r["agent"] in agents)
            and (demos is None or r["demos"] in demos)]


def _sorted(records: list[dict]) -> list[dict]:
    return sorted(records, key=lambda r: (r["demos"], task_order(r["task"]), r["task"], r["agent"]))


def _validation(record: dict) -> str:
    curve = record.get("validation") or {}
    return " / ".join(f"{v:g}" for _, v in sorted((int(s), v) for s, v in curve.items()))


def settings_note(record: dict) -> str:
    """What sets a record apart from the defaults of its agent, for a table's agent column:
    "seed S" for a seed other than 0, "H head" for the U-Net head of an agent with an equivariant
    U-Net where it is not ``TrainConfig.unet_head_input`` (``recorded_unet_head``: a record from
    before the setting is "relu"), "border B" for a non-default border of an equivariant place;
    "" for none."""
    from etn.agents.registry import recorded_unet_head, unused_settings
    from etn.config import TrainConfig

    notes = []
    if record.get("seed") not in (None, 0):
        notes.append(f"seed {record['seed']}")
    head = recorded_unet_head(record["agent"], record.get("unet_head_input"))
    if head is not None and head != TrainConfig.unet_head_input:
        notes.append(f"{head} head")
    if (record.get("place_border") not in (None, TrainConfig.place_border)
            and "place_border" not in unused_settings(record["agent"])):
        notes.append(f"border {record['place_border']}")
    return ", ".join(notes)


def markdown(records: list[dict]) -> str:
    """A markdown table: one row per record, ours beside the published value and their ratio;
    the agent column names the settings a record does not share with the defaults
    (``settings_note``), so two measurements of one cell can be told apart."""
    head = ("| task | demos | agent | ours: test % @ step | published | ours / published | validation % "
            "(each evaluation) | budget | commit |")
    rows = [head, "| " + " | ".join(["---"] * 9) + " |"]
    for r in _sorted(records):
        ref = paper_value(r["task"], r["agent"], r["demos"])
        published = "" if ref is None else f"{ref:g} ({SOURCES.get(r['agent'], '')})"
        ratio = "" if not ref else f"{r['test_reward'] / ref:.0%}"
        budget = f"{r['steps']} steps x batch {r['batch_size'] or '?'}, {r['test_episodes']} test seeds"
        note = settings_note(r)
        agent = f"{r['agent']} ({note})" if note else r["agent"]
        rows.append(f"| {r['task']} | {r['demos']} | {agent} | {r['test_reward']:.1f} @{r['best_step']} | "
                    f"{published} | {ratio} | {_validation(r)} | {budget} | {r['commit'] or ''} |")
    return "\n".join(rows)


def plot(records: list[dict], out: str | Path, agents: list[str] | None = None) -> Path:
    """Bars of our test success beside the published one: one panel per number of demos, tasks along x.

    ``agents`` fixes the order (and choice) of the bars; default: the records' agents in file order.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from etn.viz.plots import save_png

    if not records:
        raise ValueError("no learn records to plot")
    agents = agents or list(dict.fromkeys(r["agent"] for r in records))
    panels = sorted({r["demos"] for r in records})
    by_key = {(r["task"], r["agent"], r["demos"]): r for r in records}
    colours = plt.get_cmap("tab10")
    fig, axes = plt.subplots(len(panels), 1, figsize=(11, 3.4 * len(panels)), dpi=110, squeeze=False)
    width = 0.8 / max(1, len(agents))
    for ax, n in zip(axes[:, 0], panels):
        tasks = sorted({r["task"] for r in records if r["demos"] == n}, key=lambda t: (task_order(t), t))
        for i, agent in enumerate(agents):
            xs, ours, refs = [], [], []
            for j, task in enumerate(tasks):
                r = by_key.get((task, agent, n))
                if r is None:
                    continue
                x = j - 0.4 + (i + 0.5) * width
                xs.append(x)
                ours.append(r["test_reward"])
                refs.append(paper_value(task, agent, n))
            colour = colours(i % 10)
            ax.bar(xs, ours, width * 0.9, color=colour, label=f"{agent} (ours)")
            pub = [(x, v) for x, v in zip(xs, refs) if v is not None]
            if pub:  # the published value: an open bar outline over ours
                ax.bar([x for x, _ in pub], [v for _, v in pub], width * 0.9, fill=False, edgecolor="black",
                       linestyle="--", linewidth=0.9)
            for x, v in zip(xs, ours):
                ax.text(x, v + 1.5, f"{v:.0f}", ha="center", va="bottom", fontsize=6.5)
        ax.set_xticks(range(len(tasks)))
        ax.set_xticklabels(tasks, rotation=20, ha="right", fontsize=8)
        ax.set_ylim(0, 128)  # room above the 100% bars for the legend
        ax.set_yticks(range(0, 101, 20))
        ax.set_ylabel("test success (%)")
        ax.set_title(f"{n} demonstration{'s' if n > 1 else ''}: ours (filled) and published (dashed outline)",
                     fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.legend(loc="upper left", fontsize=7, ncol=len(agents))
    fig.tight_layout()
    return save_png(fig, out)


def plot_curves(records: list[dict], out: str | Path, agents: list[str] | None = None) -> Path:
    """Validation success vs SGD steps, one panel per (task, demos), one line per agent.

    The points are the periodic validation evaluations of each record (``validation``); a star
    marks the test score of the chosen checkpoint at its step. Records without a validation
    curve are left out; ``ValueError`` if none has one.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from etn.viz.plots import save_png

    records = [r for r in records if r.get("validation")]
    if not records:
        raise ValueError("no learn records with a validation curve to plot")
    agents = agents or list(dict.fromkeys(r["agent"] for r in records))
    panels = sorted({(r["task"], r["demos"]) for r in records}, key=lambda p: (p[1], task_order(p[0]), p[0]))
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.3 * rows), dpi=110, squeeze=False)
    colours = plt.get_cmap("tab10")
    for ax, (task, n) in zip(axes.flat, panels):
        for i, agent in enumerate(agents):
            r = next((r for r in records if (r["task"], r["demos"], r["agent"]) == (task, n, agent)), None)
            if r is None:
                continue
            curve = sorted((int(s), v) for s, v in r["validation"].items())
            colour = colours(i % 10)
            ax.plot([s for s, _ in curve], [v for _, v in curve], marker="o", color=colour, label=agent)
            ax.plot([r["best_step"]], [r["test_reward"]], marker="*", markersize=12, color=colour,
                    markeredgecolor="black", linestyle="none")
        ax.set_title(f"{task}, {n} demo{'s' if n > 1 else ''}", fontsize=9)
        ax.set_xlabel("SGD steps")
        ax.set_ylabel("validation success (%)")
        ax.set_ylim(-3, 105)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle("lines: validation seeds at each evaluation; stars: the chosen checkpoint on the test seeds",
                 fontsize=8)
    fig.tight_layout()
    return save_png(fig, out)
