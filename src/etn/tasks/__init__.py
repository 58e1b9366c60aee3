"""Benchmark tasks: scenes, goals and metrics, oracles (see ``etn.tasks.base``)."""

from etn.tasks.base import Goal, Task
from etn.tasks.registry import TASKS, make_task, task_names

__all__ = ["Goal", "Task", "TASKS", "make_task", "task_names"]
