"""Benchmark tasks: scenes, goals and metrics, oracles (see ``etn.tasks.base``).

``make_task(name)`` builds one; ``task_names()`` lists them without importing the simulator.
"""

from etn.tasks.registry import TASKS, make_task, task_class, task_names

__all__ = ["Goal", "Task", "TASKS", "make_task", "task_class", "task_names"]


def __getattr__(name):  # Goal and Task import the simulator, so load them on first use
    if name in ("Goal", "Task"):
        from etn.tasks import base

        return getattr(base, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
