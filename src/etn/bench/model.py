"""Model benchmark: parameters, training-step time, act time and peak memory, agents side by side.

For every (size, agent, batch) the measurement runs in a fresh Python subprocess, one
at a time, so that memory high-water marks do not leak between configurations and
every agent sees the same machine state. Inside it:

* ``params``: trainable scalars of all the agent's modules;
* ``step_s``: one training step on random 320 x 160 inputs (normalised scale) with
  random one-hot labels: forward, cross-entropy losses of pick (over H*W, or
  n_angles*H*W for the rotated-input gripper pick; plus the 18-way angle loss for
  the equivariant gripper) and place (over 36*H*W, conditioned on the labelled pick
  pixel, as in training), backward, ``Adam.step`` (lr 1e-4) - median of ``repeats``
  after ``warmup`` steps;
* ``act_s``: one decision at batch 1 without gradients, modules in eval mode: pick
  argmax (and the angle argmax), then place at that pixel and its argmax - median
  of ``repeats`` after a warm-up; measured in the batch-1 worker only;
* memory, on CPU: the process's resident-set high-water mark (``VmHWM``, reset via
  ``/proc/self/clear_refs`` before each phase) minus its resident set just before
  the phase, with freed heap returned to the OS in between (``malloc_trim``). So
  ``train_mb`` is the extra RAM the training steps needed on top of the built models
  (activations, gradients, Adam state, allocator slack) and ``act_mb`` the same for
  acting. Where the high-water mark cannot be reset, ``getrusage`` peak is used and
  the figure is a lower bound. On CUDA: ``torch.cuda.max_memory_allocated`` above the
  allocation before the phase;
* ``vs_transporter``: ``step_s`` divided by the Transporter's (suction agents) or
  the Transporter gripper's (gripper agents) at the same size and batch.

Timings on a 2-core CPU are noisy (a few %); compare only rows of one run.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

H, W = 320, 160
LR = 1e-4

#: The default agent list: the paper's two agents, its ablations, the group sizes, the grippers.
DEFAULT_AGENTS = (
    "equivariant",
    "transporter",
    "equivariant-pick",
    "equivariant-place",
    "equivariant-c4",
    "equivariant-c8",
    "equivariant-gripper",
    "transporter-gripper",
)


# -- memory ---------------------------------------------------------------------


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _hwm_mb() -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _reset_hwm() -> bool:
    """Reset the resident-set high-water mark (Linux >= 4.0); False if not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _trim_heap() -> None:
    # Return freed heap pages to the OS so the next phase's baseline is not inflated.
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


class _Memory:
    """Peak extra memory of a code phase, in MiB (see the module docstring)."""

    def __init__(self, device):
        self.device = device
        self.exact = True

    def __enter__(self):
        import torch

        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
            torch.cuda.reset_peak_memory_stats(self.device)
            self.base = torch.cuda.memory_allocated(self.device) / 2**20
        else:
            _trim_heap()
            self.exact = _reset_hwm()
            self.base = _rss_mb()
        return self

    def __exit__(self, *exc):
        import torch

        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
            self.peak = torch.cuda.max_memory_allocated(self.device) / 2**20 - self.base
        else:
            self.peak = max(0.0, _hwm_mb() - self.base)
        return False


# -- one configuration (runs in the worker process) ------------------------------------


def _timed(fn, device, warmup: int, repeats: int, budget_s: float | None = None) -> tuple[float, float, int]:
    """Median wall and process-CPU seconds of ``fn`` over ``repeats`` calls after ``warmup``.

    With ``budget_s``, fewer repeats (at least 1) are run when the warm-up suggests that
    ``repeats`` would take longer; the count actually run is returned third.
    """
    import torch

    def once():
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        return time.perf_counter() - t0, time.process_time() - c0

    last = None
    for _ in range(warmup):
        last = once()
    if budget_s is not None and last is not None and last[0] * repeats > budget_s:
        repeats = max(1, int(budget_s // max(last[0], 1e-9)))
    times = [once() for _ in range(repeats)]
    return statistics.median(t for t, _ in times), statistics.median(c for _, c in times), repeats


def _losses(models, obs, labels):
    """Sum of the pick (and angle) and place cross-entropies for one batch."""
    import torch.nn.functional as F

    pick_uv, pick_bin, place_uv, place_bin = labels
    b, _, H, W = obs.shape
    flat = pick_uv[:, 0] * W + pick_uv[:, 1]
    pick = models["pick"](obs)
    if pick.dim() == 4:  # rotated-input gripper pick: (B, n_angles, H, W), one softmax over all
        loss = F.cross_entropy(pick.reshape(b, -1), pick_bin * H * W + flat)
    else:
        loss = F.cross_entropy(pick.reshape(b, -1), flat)
    if "pick_angle" in models:
        loss = loss + F.cross_entropy(models["pick_angle"](obs, pick_uv), pick_bin)
    place = models["place"](obs, pick_uv)
    return loss + F.cross_entropy(place.reshape(b, -1), place_bin * H * W + place_uv[:, 0] * W + place_uv[:, 1])


def _act(models, obs):
    """One decision (batch 1, no grad): pick pixel and angle, then place pixel and rotation."""
    import torch

    H, W = obs.shape[-2:]
    with torch.no_grad():
        pick = models["pick"](obs)
        if pick.dim() == 4:
            idx = int(pick.reshape(-1).argmax())
            pick_bin, idx = divmod(idx, H * W)
        else:
            idx = int(pick.reshape(-1).argmax())
            pick_bin = None
        uv = torch.tensor([divmod(idx, W)], device=obs.device)
        if "pick_angle" in models:
            pick_bin = int(models["pick_angle"](obs, uv).argmax())
        place = models["place"](obs, uv)
        place_bin, place_idx = divmod(int(place.reshape(-1).argmax()), H * W)
    return uv, pick_bin, divmod(place_idx, W), place_bin


def measure(
    agent: str,
    size: str,
    batch: int,
    repeats: int = 3,
    warmup: int = 1,
    device: str = "cpu",
    act: bool = True,
    seed: int = 0,
    budget_s: float | None = None,
    shape: Sequence[int] = (H, W),
) -> dict:
    """Measure one configuration in this process; returns one result row (see ``run``).

    ``shape``: (H, W) of the random observations (multiples of 16 for the equivariant nets).
    """
    import torch

    from etn.models.registry import build_models

    H, W = (int(x) for x in shape)
    dev = torch.device(device)
    torch.manual_seed(seed)
    t0 = time.perf_counter()
    models = {k: m.to(dev) for k, m in build_models(agent, size).items()}
    build_s = time.perf_counter() - t0
    params = [p for m in models.values() for p in m.parameters() if p.requires_grad]
    row = {
        "agent": agent,
        "size": size,
        "batch": batch,
        "device": str(dev),
        "params": sum(p.numel() for p in params),
        "build_s": build_s,
        "threads": torch.get_num_threads(),
        "shape": [H, W],
    }
    g = torch.Generator().manual_seed(seed)
    n_angles = 18
    n_rot = getattr(models["place"], "n_rotations", 36)
    if act:
        for m in models.values():
            m.eval()
        obs1 = torch.randn(1, 4, H, W, generator=g).to(dev)
        with _Memory(dev) as mem:
            row["act_s"], row["act_cpu_s"], _ = _timed(lambda: _act(models, obs1), dev, warmup, repeats, budget_s)
        row["act_mb"] = mem.peak
    for m in models.values():
        m.train()
    obs = torch.randn(batch, 4, H, W, generator=g).to(dev)
    labels = (
        torch.stack([torch.randint(0, H, (batch,), generator=g), torch.randint(0, W, (batch,), generator=g)], 1).to(dev),
        torch.randint(0, n_angles, (batch,), generator=g).to(dev),
        torch.stack([torch.randint(0, H, (batch,), generator=g), torch.randint(0, W, (batch,), generator=g)], 1).to(dev),
        torch.randint(0, n_rot, (batch,), generator=g).to(dev),
    )
    opt = torch.optim.Adam(params, lr=LR)
    losses = []

    def step():
        opt.zero_grad(set_to_none=True)
        loss = _losses(models, obs, labels)
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))

    with _Memory(dev) as mem:
        row["step_s"], row["step_cpu_s"], row["repeats"] = _timed(step, dev, max(warmup, 1), repeats, budget_s)
    row["train_mb"] = mem.peak
    row["memory_exact"] = mem.exact
    row["first_loss"] = losses[0]
    return row


def _worker_main() -> None:
    """Subprocess entry: JSON kwargs of ``measure`` on stdin, JSON row on the last stdout line."""
    kwargs = json.loads(sys.stdin.read())
    print(json.dumps(measure(**kwargs)))


# -- driver -----------------------------------------------------------------------------


def resolve_device(device: str = "auto") -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return device


def _run_isolated(kwargs: dict, timeout: float | None) -> dict:
    env = dict(os.environ)
    # The worker must import this same etn (also when it is not installed, e.g. PYTHONPATH=src).
    src = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([src] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    proc = subprocess.run(
        [sys.executable, "-c", "from etn.bench.model import _worker_main; _worker_main()"],
        input=json.dumps(kwargs),
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["(no stderr)"]
        raise RuntimeError(f"benchmark worker failed for {kwargs}: {tail[0]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _baseline(agent: str) -> str:
    from etn.models.registry import AGENTS

    return "transporter-gripper" if AGENTS[agent].gripper else "transporter"


def run(
    sizes: Sequence[str] = ("lite", "default"),
    agents: Sequence[str] = DEFAULT_AGENTS,
    device: str = "auto",
    repeats: int = 3,
    batches: Sequence[int] = (1, 8),
    warmup: int = 1,
    isolate: bool = True,
    timeout: float | None = None,
    budget_s: float | None = None,
    shape: Sequence[int] = (H, W),
    progress=None,
) -> list[dict]:
    """Measure every (size, agent, batch); returns one dict per configuration.

    Keys: agent, size, batch, device, params, build_s, threads, act_s, act_cpu_s and
    act_mb (first batch only), step_s, step_cpu_s (process CPU time of all threads,
    less sensitive than wall time to other load on the machine), repeats (run after
    the warm-up; fewer than asked only under ``budget_s`` seconds per phase),
    train_mb, memory_exact, first_loss, vs_transporter (None when the matching
    baseline was not measured). ``isolate=False`` measures
    in this process (memory figures then include earlier configurations' slack).
    ``progress(row)`` is called after each configuration. A failing configuration
    (e.g. out of memory) gives a row with an ``error`` and no timings.
    """
    from etn.models.registry import AGENTS, SIZES

    for a in agents:
        if a not in AGENTS:
            raise ValueError(f"unknown agent {a!r}; expected some of {list(AGENTS)}")
    for s in sizes:
        if s not in SIZES:
            raise ValueError(f"unknown size {s!r}; expected some of {SIZES}")
    dev = resolve_device(device)
    rows = []
    for size in sizes:
        for agent in agents:
            for i, batch in enumerate(batches):
                kwargs = dict(
                    agent=agent, size=size, batch=batch, repeats=repeats, warmup=warmup, device=dev, act=i == 0,
                    budget_s=budget_s, shape=list(shape),
                )
                try:
                    row = _run_isolated(kwargs, timeout) if isolate else measure(**kwargs)
                except (RuntimeError, subprocess.TimeoutExpired) as err:
                    row = {"agent": agent, "size": size, "batch": batch, "device": dev, "error": str(err)[-300:]}
                rows.append(row)
                if progress is not None:
                    progress(row)
    by_key = {(r["agent"], r["size"], r["batch"]): r for r in rows}
    for r in rows:
        base = by_key.get((_baseline(r["agent"]), r["size"], r["batch"]))
        ok = base is not None and "step_s" in base and "step_s" in r
        r["vs_transporter"] = r["step_s"] / base["step_s"] if ok else None
    return rows


def _fmt(value, spec: str, missing: str = "-") -> str:
    return missing if value is None else format(value, spec)


def table(rows: list[dict]):
    """A rich Table of the rows."""
    from rich.table import Table

    where = f"{rows[0]['device']}, {rows[0].get('shape', [H, W])[0]}x{rows[0].get('shape', [H, W])[1]}" if rows else "?"
    t = Table(title=f"etn bench model ({where}; medians; memory above the built models)")
    for name, justify in [
        ("agent", "left"),
        ("size", "left"),
        ("batch", "right"),
        ("params", "right"),
        ("train step", "right"),
        ("step cpu", "right"),
        ("vs transporter", "right"),
        ("act", "right"),
        ("train mem", "right"),
        ("act mem", "right"),
        ("loss0", "right"),
    ]:
        t.add_column(name, justify=justify)
    for r in rows:
        if "error" in r:
            t.add_row(r["agent"], r["size"], str(r["batch"]), "", f"error: {r['error'][:60]}", *[""] * 6)
            continue
        mem_suffix = "" if r.get("memory_exact", True) else " (>=)"
        t.add_row(
            r["agent"],
            r["size"],
            str(r["batch"]),
            f"{r['params'] / 1e6:.2f} M",
            f"{r['step_s']:.3f} s",
            f"{r['step_cpu_s']:.2f} s",
            _fmt(r.get("vs_transporter"), ".2f") + ("x" if r.get("vs_transporter") is not None else ""),
            _fmt(r.get("act_s"), ".3f") + (" s" if r.get("act_s") is not None else ""),
            f"{r['train_mb']:.0f} MB{mem_suffix}",
            _fmt(r.get("act_mb"), ".0f") + (" MB" if r.get("act_mb") is not None else ""),
            f"{r['first_loss']:.2f}",
        )
    return t


def main(
    sizes: Sequence[str] = ("lite", "default"),
    agents: Sequence[str] = DEFAULT_AGENTS,
    device: str = "auto",
    repeats: int = 3,
    batches: Sequence[int] = (1, 8),
    warmup: int = 1,
    json_out: str | Path | None = None,
    budget_s: float | None = None,
    console=None,
) -> list[dict]:
    """Run the benchmark, print a live progress line per configuration and the table; return the rows."""
    from rich.console import Console

    if console is None:
        console = Console()
        if not console.is_terminal:  # a pipe or file: do not squeeze the table to 80 columns
            console = Console(width=170)

    def progress(r):
        if "error" in r:
            console.print(f"[red]{r['agent']} {r['size']} b{r['batch']}: {r['error']}[/red]")
        else:
            console.print(
                f"{r['agent']:<20} {r['size']:<8} b{r['batch']:<3} step {r['step_s']:.3f} s "
                f"(cpu {r['step_cpu_s']:.2f} s, {r['repeats']} repeats)"
            )

    rows = run(sizes, agents, device, repeats, batches, warmup, budget_s=budget_s, progress=progress)
    console.print(table(rows))
    if json_out is not None:
        Path(json_out).write_text(json.dumps(rows, indent=1))
    return rows


def cli(argv: Sequence[str] | None = None) -> list[dict]:
    """``python -m etn.bench.model [--sizes lite] [--batch 1] [--agents a,b] [--repeats 3]``."""
    p = argparse.ArgumentParser(prog="python -m etn.bench.model", description=__doc__.split("\n")[0])
    p.add_argument("--sizes", default="lite,default", help="comma-separated: lite,default")
    p.add_argument("--agents", default=",".join(DEFAULT_AGENTS), help="comma-separated agent names")
    p.add_argument("--batch", default="1,8", help="comma-separated batch sizes")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--device", default="auto")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    p.add_argument("--budget", type=float, default=None, help="max seconds of repeats per phase (>= 1 repeat)")
    a = p.parse_args(argv)
    split = lambda s: [x for x in s.split(",") if x]  # noqa: E731
    return main(
        split(a.sizes), split(a.agents), a.device, a.repeats, [int(b) for b in split(a.batch)], a.warmup, a.json, a.budget
    )


if __name__ == "__main__":
    cli()
