"""Model benchmark: parameters, training-step time, act time and memory, agents side by side.

For each size all agents are built in one process and timed *interleaved* within
their comparison group (suction agents with the Transporter, gripper agents with the
Transporter gripper): after a warm-up, every round runs one call of every agent of
the group (in an order rotated each round) and the medians of ``repeats`` rounds are
reported. On a shared machine other load then slows every agent alike, so the ratios
stay meaningful even when the absolute times do not (measuring agents one after
another, 2-10x swings between identical sub-models were seen under load). With 2+
threads on an oversubscribed CPU, OpenMP spin-waiting inflates both wall and CPU time
unevenly; ``threads=1`` makes ``step_cpu_s`` close to the pure compute time.

* ``params``: trainable scalars of all the agent's modules;
* ``step_s``: one training step on random (B, 4, 320, 160) inputs (normalised scale),
  the same for every agent, with random one-hot labels: ``Agent.loss`` (the loss
  ``etn train`` minimises: cross-entropies
  of pick (over H*W, or n_angles*H*W for the rotated-input gripper pick; plus the
  18-way angle loss for the equivariant gripper) and place (over 36*H*W, conditioned
  on the labelled pick pixel), backward, ``Adam.step`` (lr 1e-4);
  ``step_cpu_s`` is the process CPU time of that step (all threads);
* ``act_s``: one ``Agent.act`` at batch 1 (no gradients, eval mode): pick argmax (and
  the angle argmax), then place at that pixel and its argmax;
* memory, on CPU, in one more call of each job after the timed ones (so that the timed calls
  run on a warm heap, as in a training loop): the process's resident-set high-water mark
  (``VmHWM``, reset through ``/proc/self/clear_refs`` just before the call, after
  freed heap is returned to the OS with ``malloc_trim``) minus its resident set
  just before the call, ``step_mb`` / ``act_mb``: the
  activations, gradients (freed between steps) and temporaries of one call.
  ``train_mb`` adds what stays resident for training, weights and Adam's two
  moments (12 bytes per parameter). The Python/torch runtime (~0.3 GB) is not
  included. Where the high-water mark cannot be reset, no memory is reported. On
  CUDA: ``torch.cuda.max_memory_allocated`` above the allocation before the call;
* ``vs_transporter``: ``step_s`` divided by the Transporter's (suction agents) or
  the Transporter gripper's (gripper agents) at the same size, batch and precision;
* ``precision`` (``etn.precision``): each agent is built once per precision asked for, with the
  same initial weights, and the copies are timed interleaved with the rest of its group, through
  ``Agent.autocast()`` as training and the policy run them.

Full runs are long on a CPU (the default-size rotated-input gripper pick runs 18
copies of a 358 x 358 image through a 7.5 M-parameter ResNet); use subsets
(``etn bench model --sizes lite --batches 1``) or ``--budget`` seconds per agent and phase.
"""

from __future__ import annotations

import ctypes
import json
import os
import statistics
import time
from collections.abc import Sequence
from pathlib import Path

from etn.config import resolve_device
from etn.precision import check_precision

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
        elif self.exact:
            self.peak = max(0.0, _hwm_mb() - self.base)
        else:  # a lifetime high-water mark says nothing about this call: report nothing
            self.peak = None
        return False


# -- measurement ------------------------------------------------------------------------


def _sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _clock(fn, device) -> tuple[float, float]:
    """Wall and process-CPU seconds of one call."""
    _sync(device)
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    _sync(device)
    return time.perf_counter() - t0, time.process_time() - c0


class _Agent:
    """One agent (``etn.agents.Agent``), its optimiser and measurements for one size.

    The timed calls are the agent's own ``loss`` + backward + Adam step, and ``act``: the
    same code that ``etn train`` and the policy API run.
    """

    def __init__(self, name: str, size: str, device, precision: str = "fp32"):
        import torch

        from etn.agents.agent import Agent
        from etn.agents.registry import AGENTS, build_networks
        from etn.train import make_optimizer

        self.name, self.size, self.device = name, size, device
        self.channels = 8 if AGENTS[name].goal else 4  # goal agents take o_t || o_g
        t0 = time.perf_counter()
        models = build_networks(name, size)
        self.agent = Agent(pick=models["pick"], place=models["place"], angle=models.get("pick_angle")).to(device)
        self.agent.precision = precision
        self.build_s = time.perf_counter() - t0
        self.params = [p for p in self.agent.parameters() if p.requires_grad]
        self.n_params = sum(p.numel() for p in self.params)
        self.opt = make_optimizer(self.params, LR, device)
        self.losses: list[float] = []

    def train_step(self, obs, labels) -> None:
        from etn.bench.profile import phase

        self.agent.train()
        self.opt.zero_grad(set_to_none=True)  # gradients are allocated inside the measured step
        with phase("forward"), self.agent.autocast():  # as etn.train does
            loss, _ = self.agent.loss(obs, labels)
        with phase("backward"):
            loss.backward()
        with phase("optimizer"):
            self.opt.step()
        self.losses.append(float(loss.detach()))

    def act(self, obs) -> dict:
        self.agent.eval()
        with self.agent.autocast():  # as etn.policy.Policy does
            return self.agent.act(obs)


def _labels(batch: int, h: int, w: int, n_rotations: int, g, device):
    import torch

    def uv():
        return torch.stack([torch.randint(0, h, (batch,), generator=g), torch.randint(0, w, (batch,), generator=g)], 1)

    return {
        "pick_uv": uv().to(device),
        "pick_bin": torch.randint(0, 18, (batch,), generator=g).to(device),
        "place_uv": uv().to(device),
        "place_bin": torch.randint(0, n_rotations, (batch,), generator=g).to(device),
    }


def _max_or_none(values):
    return None if not values or any(v is None for v in values) else max(values)


def _interleaved(jobs: dict, device, warmup: int, repeats: int, budget_s: float | None) -> dict:
    """Time ``jobs`` (name -> zero-argument callable) side by side.

    Each job gets ``warmup`` calls first; then ``repeats`` rounds call every job once, in an
    order rotated by one each round, so that other load on the machine hits every job
    alike. Then each job is called once more for its memory. Returns name -> dict(wall=[...],
    cpu=[...], mem=[...], error=str | None); ``mem`` holds the peak extra memory (MiB) of that
    last, untimed call (empty after an error). With ``budget_s`` a job
    whose warm-up says ``repeats`` calls would exceed it is timed fewer times (>= 1).
    """
    out = {n: {"wall": [], "cpu": [], "mem": [], "error": None, "want": repeats} for n in jobs}
    for name, fn in jobs.items():
        try:
            last = None
            for _ in range(warmup):
                last = _clock(fn, device)[0]
            if budget_s is not None and last is not None and last * repeats > budget_s:
                out[name]["want"] = max(1, int(budget_s // max(last, 1e-9)))
        except (RuntimeError, MemoryError) as err:  # e.g. out of memory: report, go on
            out[name]["error"] = f"{type(err).__name__}: {err}"[:300]
    names = list(jobs)
    for r in range(repeats):
        for name in names[r % len(names) :] + names[: r % len(names)]:
            res = out[name]
            if res["error"] or len(res["wall"]) >= res["want"]:
                continue
            try:
                wall, cpu = _clock(jobs[name], device)
            except (RuntimeError, MemoryError) as err:
                res["error"] = f"{type(err).__name__}: {err}"[:300]
                continue
            res["wall"].append(wall)
            res["cpu"].append(cpu)
    # Memory in one more call each, untimed: the heap given back to the OS before it makes that
    # call page-fault all its memory anew, which a training loop's reused heap does not (timed
    # that way, a lite equivariant step took 1.02 s, and 0.88 s on a warm heap in the next run).
    for name in names:
        res = out[name]
        if res["error"]:
            continue
        try:
            with _Memory(device) as mem:
                jobs[name]()
        except (RuntimeError, MemoryError) as err:
            res["error"] = f"{type(err).__name__}: {err}"[:300]
            continue
        res["mem"].append(mem.peak)
    return out


def run(
    sizes: Sequence[str] = ("lite", "default"),
    agents: Sequence[str] = DEFAULT_AGENTS,
    device: str = "auto",
    repeats: int = 3,
    batches: Sequence[int] = (1, 8),
    warmup: int = 1,
    budget_s: float | None = None,
    shape: Sequence[int] = (H, W),
    seed: int = 0,
    threads: int | None = None,
    progress=None,
    precisions: Sequence[str] = ("fp32",),
    profile_dir: str | Path | None = None,
) -> list[dict]:
    """Measure every (size, agent, batch, precision), agents side by side; one dict per configuration.

    Keys: agent, size, batch, precision, device, shape, threads, params, build_s; act_s, act_cpu_s,
    act_mb (first batch only; ``act`` runs at batch 1); step_s, step_cpu_s (process CPU
    time of all threads, less sensitive than wall time to other load), step_min_s and
    step_max_s (the fastest and slowest timed step: the spread on a drifting machine), repeats (timed
    calls: ``repeats``, fewer only under ``budget_s`` seconds per job), step_mb (peak
    extra memory of a training step), train_mb (step_mb plus the resident weights and
    Adam moments, 12 bytes per parameter; the memory figures are None where the
    high-water mark cannot be reset), first_loss (first batch size only: the untrained
    model's loss, about ln(HW) + ln(36HW) = 25.3 at 320 x 160 for untrained suction agents),
    vs_transporter (step_s over the Transporter's (suction) or Transporter gripper's
    (gripper agents) at the same size, batch and precision; None if that was not measured).
    ``precisions`` (``etn.precision.PRECISIONS``): each agent is built once per precision and the
    copies are interleaved with the rest of its group, so fp32 and bf16 are timed side by side.
    A configuration that fails (e.g. out of memory) gives a row with ``error``.
    ``shape`` is (H, W) of the random observations (multiples of 16). ``threads`` sets
    ``torch.set_num_threads`` for the run (restored afterwards); on a machine shared with
    other jobs, 1 thread can be both faster and steadier than 2 (OpenMP spin-waits).
    ``progress(row)`` is called as rows complete. With ``profile_dir``, each agent's step at the
    first batch size and its act are profiled once more after the timed calls
    (``etn.bench.profile``: seconds by op group and by network), one Markdown file per agent,
    size and precision in that folder, ``profiles.json`` (label -> ``profile_call``'s result) and
    ``shares.png``, the op groups' shares of them all.
    """
    import torch

    from etn.agents.registry import AGENTS
    from etn.models.registry import SIZES

    agents = tuple(agents) if agents else DEFAULT_AGENTS  # None or () -> all
    sizes = tuple(sizes) if sizes else SIZES
    for a in agents:
        if a not in AGENTS:
            raise ValueError(f"unknown agent {a!r}; expected some of {list(AGENTS)}")
    for s in sizes:
        if s not in SIZES:
            raise ValueError(f"unknown size {s!r}; expected some of {SIZES}")
    precisions = tuple(precisions) if precisions else ("fp32",)
    dev = torch.device(resolve_device(device))
    for p in precisions:
        check_precision(p, dev)  # a ValueError naming the choices; a warning where bf16 is emulated
    h, w = (int(x) for x in shape)
    if profile_dir is not None:  # fail now, not after minutes of timing
        try:
            Path(profile_dir).mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ValueError(f"cannot write profiles to {profile_dir}: {err.strerror or err}") from None
    previous_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        rows = _run(sizes, agents, precisions, dev, repeats, batches, warmup, budget_s, h, w, seed, progress,
                    profile_dir)
    finally:
        torch.set_num_threads(previous_threads)
    by_key = {(r["agent"], r["size"], r["batch"], r["precision"]): r for r in rows}
    for r in rows:
        base = by_key.get((_baseline(r["agent"]), r["size"], r["batch"], r["precision"]))
        ok = base is not None and "step_s" in base and "step_s" in r
        r["vs_transporter"] = r["step_s"] / base["step_s"] if ok else None
    return rows


def _profile(built: dict, inputs: dict, labels: dict, dev, size: str, out: Path, results: dict) -> None:
    """One profiled step (at the first batch size) and one act of each agent: ``out/AGENT-SIZE-PRECISION.md``;
    the results are added to ``results`` ("AGENT SIZE PRECISION step|act" -> ``profile_call``'s dict)."""
    import torch

    from etn.bench.profile import format_profile, profile_call
    from etn.io import atomic_write_text

    for (name, precision), ag in built.items():  # ``run`` made ``out`` before any timing
        x = inputs[(name, precision)]
        step = profile_call(lambda: ag.train_step(x, labels), dev, ag.agent)
        one = x[:1].clone()
        ag.act(one)  # the policy's steady state: the step changed the weights, the act re-expands once
        act = profile_call(lambda: ag.act(one), dev, ag.agent)
        where = f"{dev}, {torch.get_num_threads()} threads, {x.shape[-2]}x{x.shape[-1]}"
        text = (f"# {name}, {size}, {precision} ({where})\n\n"
                + format_profile(f"training step, batch {x.shape[0]}", step) + "\n"
                + format_profile("act, batch 1", act))
        atomic_write_text(out / f"{name}-{size}-{precision}.md", text)
        results[f"{name} {size} {precision} step"] = step
        results[f"{name} {size} {precision} act"] = act


def _run(sizes, agents, precisions, dev, repeats, batches, warmup, budget_s, h, w, seed, progress,
         profile_dir=None) -> list[dict]:
    import torch

    rows = []
    profiles: dict[str, dict] = {}  # label -> profile (with profile_dir), drawn together at the end
    for size in sizes:
        built = {}  # (agent, precision) -> _Agent; the same initial weights at every precision
        for a in agents:
            for p in precisions:
                torch.manual_seed(seed)
                built[(a, p)] = _Agent(a, size, dev, p)
        g = torch.Generator().manual_seed(seed)
        for i, batch in enumerate(batches):
            # The same observations and labels for every agent.
            obs = torch.randn(batch, 4, h, w, generator=g).to(dev)
            labels = _labels(batch, h, w, 36, g, dev)
            # goal-conditioned agents take o_t || o_g: the same scene and a goal image after it
            goal = torch.randn(batch, 4, h, w, generator=g).to(dev)
            inputs = {a: obs if ag.channels == 4 else torch.cat([obs, goal], 1) for a, ag in built.items()}
            # Interleave within each comparison group (suction agents with the Transporter,
            # gripper agents with the Transporter gripper): the gripper baseline's long steps
            # would otherwise make every round minutes long and the load drift within it.
            groups: dict[str, list[tuple]] = {}
            for a in built:
                groups.setdefault(_baseline(a[0]), []).append(a)
            acts, steps = {}, {}
            for members in groups.values():
                if i == 0:
                    ones = {a: inputs[a][:1].clone() for a in members}
                    acts.update(_interleaved(
                        {a: (lambda ag=built[a], x=ones[a]: ag.act(x)) for a in members}, dev, warmup, repeats, budget_s
                    ))
                steps.update(_interleaved(
                    {a: (lambda ag=built[a], x=inputs[a]: ag.train_step(x, labels)) for a in members},
                    dev, max(warmup, 1), repeats, budget_s,
                ))
            if i == 0 and profile_dir is not None:
                _profile(built, inputs, labels, dev, size, Path(profile_dir), profiles)
            for a, ag in built.items():
                row = {
                    "agent": a[0], "size": size, "batch": batch, "precision": a[1], "device": str(dev), "shape": [h, w],
                    "threads": torch.get_num_threads(), "params": ag.n_params, "build_s": ag.build_s,
                }
                res = steps[a]
                if a in acts and acts[a]["wall"]:
                    row.update(act_s=statistics.median(acts[a]["wall"]), act_cpu_s=statistics.median(acts[a]["cpu"]),
                               act_mb=_max_or_none(acts[a]["mem"]))
                if res["error"] or not res["wall"]:
                    row["error"] = res["error"] or "not measured"
                else:
                    row.update(
                        step_s=statistics.median(res["wall"]), step_cpu_s=statistics.median(res["cpu"]),
                        step_min_s=min(res["wall"]), step_max_s=max(res["wall"]),
                        repeats=len(res["wall"]), step_mb=_max_or_none(res["mem"]),
                        # the untrained model's loss; later batches start from trained weights
                        first_loss=ag.losses[0] if i == 0 else None,
                    )
                    row["train_mb"] = None if row["step_mb"] is None else row["step_mb"] + 12 * ag.n_params / 2**20
                rows.append(row)
                if progress is not None:
                    progress(row)
            del obs, goal, inputs, labels
        del built
        _trim_heap()
    if profiles:
        from etn.bench.profile import plot_shares
        from etn.io import atomic_write_text

        atomic_write_text(Path(profile_dir) / "profiles.json", json.dumps(profiles, indent=1))
        plot_shares(profiles, Path(profile_dir) / "shares.png")
    return rows


def _baseline(agent: str) -> str:
    from etn.agents.registry import AGENTS

    return "transporter-gripper" if AGENTS[agent].gripper else "transporter"


def _mb(value) -> str:
    return "-" if value is None else f"{value:.0f} MB"


def table(rows: list[dict]):
    """A rich Table of the rows (see ``run`` for the fields)."""
    from rich.table import Table

    where = "?"
    if rows:
        h, w = rows[0].get("shape", [H, W])
        where = f"{rows[0]['device']}, {h}x{w}, threads {rows[0].get('threads', '?')}"
    t = Table(title=f"etn bench model ({where}; medians, agents interleaved)")
    for name in ("agent", "size", "batch", "precision", "params", "train step", "step cpu", "vs transporter", "act",
                 "train mem", "act mem", "loss0"):
        t.add_column(name, justify="left" if name in ("agent", "size", "precision") else "right")
    for r in rows:
        precision = r.get("precision", "fp32")
        if "error" in r:
            t.add_row(r["agent"], r["size"], str(r["batch"]), precision, "", f"error: {r['error'][:60]}", *[""] * 6)
            continue
        vs = r.get("vs_transporter")
        t.add_row(
            r["agent"],
            r["size"],
            str(r["batch"]),
            precision,
            f"{r['params'] / 1e6:.2f} M",
            f"{r['step_s']:.3f} s",
            f"{r['step_cpu_s']:.2f} s",
            "-" if vs is None else f"{vs:.2f}x",
            "-" if r.get("act_s") is None else f"{r['act_s']:.3f} s",
            _mb(r.get("train_mb")),
            _mb(r.get("act_mb")),
            "-" if r.get("first_loss") is None else f"{r['first_loss']:.2f}",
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
    threads: int | None = None,
    console=None,
    precisions: Sequence[str] = ("fp32",),
    profile_dir: str | Path | None = None,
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
                f"{r['agent']:<20} {r['size']:<8} b{r['batch']:<3} {r['precision']:<5} step {r['step_s']:.3f} s "
                f"(cpu {r['step_cpu_s']:.2f} s, {r['repeats']} repeats, {r['step_min_s']:.3f}-{r['step_max_s']:.3f} s)"
            )

    rows = run(sizes, agents, device, repeats, batches, warmup, budget_s=budget_s, threads=threads, progress=progress,
               precisions=precisions, profile_dir=profile_dir)
    console.print(table(rows))
    if profile_dir is not None:
        console.print(f"profiles of one step and one act per agent: {profile_dir}/")
    if json_out is not None:
        from etn.io import atomic_write_text

        atomic_write_text(Path(json_out), json.dumps(rows, indent=1))
    return rows
