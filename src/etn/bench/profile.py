"""Where the time of one training step or one act goes: ``torch.profiler``, by op group and network.

``profile_call(fn, device, agent)`` runs ``fn`` once under the profiler and returns

* ``wall_s``: the profiled call's wall time (the profiler adds a few percent);
* ``groups``: seconds per op group (``GROUPS``), from each op's *self* time (the time not spent in
  ops it called), so the groups partition the profiled time: convolutions forward and backward,
  the steerable filter expansion, copies and casts, padding, pooling, upsampling, the rotation
  lift (``grid_sample``), the FFT correlation, softmax and cross-entropy, the optimiser,
  element-wise ops, allocation, "python" (the self time of the ranges below: interpreter and
  framework work between ops) and "other";
* ``networks``: inclusive forward seconds of each network of the agent (``pick``,
  ``pick_angle``, ``place.phi``, ``place.psi``, ``place.key``...), and of the ``forward``,
  ``backward`` and ``optimizer`` phases when ``fn`` marks them with ``phase(name)``;
* ``ops``: the 25 ops with the most self time: op, seconds, calls.

On CPU the times are CPU time of the calling thread's ops (intra-op threads included in an op's
span); on CUDA they are device times. ``format_profile`` renders a result as Markdown tables,
which ``etn bench model --profile DIR`` writes per agent, size and precision; ``plot_shares``
draws the groups' shares of several profiles as stacked bars (``DIR/shares.png``).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import torch

__all__ = ["GROUPS", "op_group", "phase", "network_ranges", "profile_call", "format_profile", "plot_shares"]

#: (group, substrings of profiler op names), matched case-insensitively in this order: the first
#: group with a substring in the op's name takes it (backward ops before their forwards).
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("convolution backward", ("convolution_backward", "convolutionbackward")),
    ("convolution forward", ("convolution", "conv2d")),
    ("filter expansion", ("expandchannelslast", "bmm", "einsum")),
    ("copies and casts", ("copy", "aten::to", "contiguous", "clone", "aten::cat", "catbackward")),
    ("padding", ("pad",)),
    ("pooling", ("pool",)),
    ("upsampling", ("upsample",)),
    ("rotation lift (grid_sample)", ("grid_sample", "gridsample")),
    ("FFT correlation", ("fft",)),
    ("softmax and cross-entropy", ("softmax", "nll_loss", "cross_entropy")),
    ("optimizer", ("adam", "optimizer.step")),
    ("element-wise (activations, adds, sums)",
     ("relu", "threshold", "clamp", "aten::add", "aten::sum", "aten::mul", "aten::div", "fill_", "zero_",
      "addbackward", "mulbackward", "sumbackward")),
    ("allocation", ("empty", "resize_")),
)

_RANGE = "etn:"  # prefix of the ranges this module records


def op_group(key: str) -> str:
    """The ``GROUPS`` name of a profiler op name, "python" for this module's ranges, else "other"."""
    if key.startswith(_RANGE):
        return "python"
    low = key.lower()
    for name, needles in GROUPS:
        if any(n in low for n in needles):
            return name
    return "other"


def phase(name: str):
    """A profiler range named ``name`` (``forward``, ``backward``, ``optimizer``) inside ``profile_call``."""
    return torch.profiler.record_function(_RANGE + name)


def _networks(agent) -> dict[str, torch.nn.Module]:
    nets = {}
    for role, attr in (("pick", "pick"), ("pick_angle", "angle"), ("place", "place")):
        module = getattr(agent, attr, None)
        if module is None:
            continue
        children = [(n, c) for n, c in module.named_children() if any(True for _ in c.parameters())]
        if role == "place" and len(children) > 1:  # phi and psi (key, query, goal): each its own row
            nets.update((f"place.{n}", c) for n, c in children)
        else:
            nets[role] = module
    return nets


@contextlib.contextmanager
def network_ranges(agent):
    """Mark every forward of the agent's networks (``pick``, ``pick_angle``, ``place.*``) as a range."""
    handles, open_ranges = [], []
    for name, module in _networks(agent).items():
        def enter(_module, _args, name=name):
            rf = phase(name)
            rf.__enter__()
            open_ranges.append(rf)

        def leave(_module, _args, _out):
            if open_ranges:
                open_ranges.pop().__exit__(None, None, None)

        handles += [module.register_forward_pre_hook(enter), module.register_forward_hook(leave)]
    try:
        yield
    finally:
        for h in handles:
            h.remove()
        while open_ranges:  # a forward that raised
            open_ranges.pop().__exit__(None, None, None)


@contextlib.contextmanager
def _quiet_stderr():
    """Silence file descriptor 2 (torch's profiler backend logs a line at every start and stop)."""
    import os
    import sys

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def profile_call(fn, device, agent) -> dict:
    """Profile one call of ``fn`` (zero arguments) with the agent's networks marked (module docstring)."""
    import time

    from torch.profiler import ProfilerActivity, profile

    cuda = torch.device(device).type == "cuda"
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    prof = profile(activities=activities)
    with network_ranges(agent):
        with _quiet_stderr():
            prof.start()
        try:
            if cuda:
                torch.cuda.synchronize(device)
            t0 = time.perf_counter()
            fn()
            if cuda:
                torch.cuda.synchronize(device)
            wall = time.perf_counter() - t0
        finally:
            with _quiet_stderr():
                prof.stop()
    self_attr = "self_device_time_total" if cuda else "self_cpu_time_total"
    total_attr = "device_time_total" if cuda else "cpu_time_total"
    groups: dict[str, float] = {}
    networks: dict[str, float] = {}
    ops = []
    for ev in prof.key_averages():
        self_s = getattr(ev, self_attr) / 1e6
        if ev.key.startswith(_RANGE):
            networks[ev.key[len(_RANGE):]] = getattr(ev, total_attr) / 1e6
        if self_s <= 0:
            continue
        group = op_group(ev.key)
        groups[group] = groups.get(group, 0.0) + self_s
        if group != "python":
            ops.append({"op": ev.key, "self_s": self_s, "calls": ev.count})
    ops.sort(key=lambda o: -o["self_s"])
    return {
        "wall_s": wall,
        "device": "cuda" if cuda else "cpu",
        "groups": dict(sorted(groups.items(), key=lambda kv: -kv[1])),
        "networks": networks,
        "ops": ops[:25],
    }


def format_profile(title: str, result: dict) -> str:
    """Markdown: a heading, the groups with their shares, the networks and phases, the top ops."""
    total = sum(result["groups"].values()) or 1.0
    kind = "device" if result["device"] == "cuda" else "CPU"
    lines = [f"## {title}", "", f"wall {result['wall_s']:.3f} s under the profiler; {kind} self time {total:.3f} s", "",
             "| op group | s | share |", "| --- | --- | --- |"]
    lines += [f"| {g} | {s:.3f} | {100 * s / total:.1f}% |" for g, s in result["groups"].items()]
    if result["networks"]:
        lines += ["", "| range (inclusive, forward for networks) | s |", "| --- | --- |"]
        lines += [f"| {n} | {s:.3f} |" for n, s in result["networks"].items()]
    lines += ["", "| op (most self time) | s | calls |", "| --- | --- | --- |"]
    lines += [f"| `{o['op']}` | {o['self_s']:.4f} | {o['calls']} |" for o in result["ops"]]
    return "\n".join(lines) + "\n"


#: the groups drawn on their own by ``plot_shares`` (the others are summed as "the rest")
PLOTTED = ("convolution backward", "convolution forward", "copies and casts", "filter expansion",
           "element-wise (activations, adds, sums)", "padding", "upsampling", "FFT correlation")


def plot_shares(results: dict[str, dict], out) -> Path:
    """Stacked horizontal bars of each profile's op-group shares (``PLOTTED``, then the rest).

    results: label -> a ``profile_call`` result (e.g. "equivariant default bf16 step"), drawn top
    to bottom in that order, each bar annotated with its profiled wall time. Returns ``out``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from etn.viz.plots import save_png

    labels = list(results)
    names = list(PLOTTED) + ["the rest"]
    colours = plt.get_cmap("tab10").colors
    fig, ax = plt.subplots(figsize=(11, 0.45 * len(labels) + 1.8))
    left = [0.0] * len(labels)
    for k, name in enumerate(names):
        widths = []
        for label in labels:
            groups = results[label]["groups"]
            if name == "the rest":
                part = sum(v for g, v in groups.items() if g not in PLOTTED)
            else:
                part = groups.get(name, 0.0)
            widths.append(100.0 * part / (sum(groups.values()) or 1.0))
        ax.barh(labels, widths, left=left, color=colours[k % len(colours)], label=name)
        left = [a + b for a, b in zip(left, widths)]
    for i, label in enumerate(labels):
        ax.text(101, i, f"{results[label]['wall_s']:.2f} s", va="center", fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(0, 110)
    ax.set_xlabel("share of the profiled call's self time (%)")
    ax.legend(ncol=3, fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    fig.tight_layout()
    return save_png(fig, out)
