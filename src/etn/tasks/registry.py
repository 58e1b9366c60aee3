"""Task names -> task classes."""

from __future__ import annotations

from etn.tasks.align_box_corner import AlignBoxCorner
from etn.tasks.base import Task
from etn.tasks.block_insertion import BlockInsertion
from etn.tasks.place_red_in_green import PlaceRedInGreen
from etn.tasks.stack_block_pyramid import StackBlockPyramid

TASKS: dict[str, type[Task]] = {
    cls.name: cls for cls in (BlockInsertion, PlaceRedInGreen, AlignBoxCorner, StackBlockPyramid)
}


def task_names() -> list[str]:
    """The registered task names, e.g. ``"block-insertion"``."""
    return list(TASKS)


def make_task(name: str) -> Task:
    """A fresh task object for ``name``; ``ValueError`` listing the valid names otherwise."""
    try:
        return TASKS[name]()
    except (KeyError, TypeError):
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}") from None
