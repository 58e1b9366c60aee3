"""How many torch threads a long job uses: every core while the machine is otherwise idle,
fewer while other processes keep cores busy.

Why (README, "Threads"; docs/SPEED.md): OpenMP threads that spin-wait for each other are the fastest
on an idle CPU (a lite training step on two cores: 0.63-0.91 s spinning, 1.09-1.15 s when idle
threads sleep, ``OMP_WAIT_POLICY=PASSIVE``), and the slowest when two jobs share the cores (two
2-thread runs: 3.1-5.5 s a step each spinning, 1.5-1.7 s sleeping, 1.1-1.2 s with one thread
each). So the ``etn`` command keeps OpenMP's default short spin and, unless ``--threads`` fixes
the count, runs a ``ThreadGovernor`` (in train, evaluate, quickstart, bench learn and bench
converge): the training and evaluation loops call ``adapt()`` once per
step or episode, and the count follows the cores the *other* processes leave free.

How the load of the others is read (Linux): the CPU time of the whole machine
(``/proc/stat``, every core's busy ticks) minus this process's own (``/proc/self/stat``,
user + system, all its threads) over the last ``interval_s`` seconds, in cores. The threads
then are ``cores - round(others)``, clipped to [1, ``max_threads``]. Where ``/proc`` is not
there (macOS, Windows) the governor never changes the count, and ``etn.cli.main`` lets idle
threads sleep instead (``passive_waits_needed``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

__all__ = ["ThreadGovernor", "adapt", "available_cores", "governor", "passive_waits_needed", "set_governor"]

_PROC_STAT = Path("/proc/stat")
_PROC_SELF_STAT = Path("/proc/self/stat")


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` where that is unknown)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def passive_waits_needed() -> bool:
    """Whether idle OpenMP threads should sleep (``OMP_WAIT_POLICY=PASSIVE``): where the load
    of other processes cannot be read, a governor cannot step aside for them."""
    return not _readable(_PROC_STAT) or not _readable(_PROC_SELF_STAT)


def _readable(path: Path) -> bool:
    try:
        path.read_bytes()
        return True
    except OSError:
        return False


def _machine_busy_ticks() -> int:
    """Busy clock ticks of all cores since boot (``/proc/stat``'s first line, less idle and iowait)."""
    fields = _PROC_STAT.read_text().split("\n", 1)[0].split()
    values = [int(v) for v in fields[1:9]]  # user nice system idle iowait irq softirq steal
    return sum(values) - values[3] - values[4]


def _own_ticks() -> int:
    """Clock ticks this process (all its threads) has run, user + system (``/proc/self/stat``)."""
    text = _PROC_SELF_STAT.read_text()
    rest = text[text.rindex(")") + 2 :].split()  # the name in parentheses may hold spaces
    return int(rest[11]) + int(rest[12])  # fields 14 and 15 of proc(5): utime, stime


class ThreadGovernor:
    """Sets ``torch.set_num_threads`` from the other processes' load; see the module docstring.

    max_threads: the most threads (default: ``torch.get_num_threads()`` at construction, one
        per core); cores: the cores shared with the others (default ``available_cores()``);
    interval_s: the shortest window the load is averaged over (``adapt`` calls in between
        return at once, after one clock read).

    ``adapt() -> int``: the thread count now in force. ``others`` is the last measured load of
    the other processes, in cores (None before the first window ends); ``changes`` counts the
    switches made.
    """

    def __init__(self, max_threads: int | None = None, cores: int | None = None, interval_s: float = 2.0):
        import torch

        self.max_threads = max(1, max_threads if max_threads is not None else torch.get_num_threads())
        self.cores = max(1, cores if cores is not None else available_cores())
        if interval_s <= 0:
            raise ValueError(f"interval_s must be positive, got {interval_s}")
        self.interval_s = interval_s
        self.enabled = not passive_waits_needed()
        self.others: float | None = None
        self.changes = 0
        self._tick_hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        self._last = self._sample() if self.enabled else None

    def _sample(self) -> tuple[float, int, int]:
        return time.monotonic(), _machine_busy_ticks(), _own_ticks()

    def threads_for(self, others: float) -> int:
        """The thread count when the other processes use ``others`` cores."""
        return max(1, min(self.max_threads, self.cores - int(others + 0.5)))

    def adapt(self) -> int:
        import torch

        if not self.enabled:
            return torch.get_num_threads()
        now = time.monotonic()
        if now - self._last[0] < self.interval_s:
            return torch.get_num_threads()
        sample = self._sample()
        seconds = sample[0] - self._last[0]
        others = ((sample[1] - self._last[1]) - (sample[2] - self._last[2])) / self._tick_hz / seconds
        self._last = sample
        self.others = max(0.0, others)
        want = self.threads_for(self.others)
        if want != torch.get_num_threads():
            torch.set_num_threads(want)
            self.changes += 1
        return want


_GOVERNOR: ThreadGovernor | None = None


def set_governor(gov: ThreadGovernor | None) -> None:
    """Make ``gov`` the one ``adapt()`` consults (None: the thread count stays as it is)."""
    global _GOVERNOR
    _GOVERNOR = gov


def governor() -> ThreadGovernor | None:
    """The governor ``adapt()`` consults, if one is set (the ``etn`` command sets one unless
    ``--threads`` is given)."""
    return _GOVERNOR


def adapt() -> None:
    """One poll of the process's governor, if any: the loops of training and evaluation call it
    once per step or episode; without a governor it does nothing."""
    if _GOVERNOR is not None:
        _GOVERNOR.adapt()
