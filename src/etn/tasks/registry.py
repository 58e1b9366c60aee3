"""Task names -> task classes, imported on demand (so listing names imports no simulator)."""

from __future__ import annotations

import importlib

#: Task name -> "module:Class" of its implementation.
TASKS: dict[str, str] = {
    "block-insertion": "etn.tasks.block_insertion:BlockInsertion",
    "place-red-in-green": "etn.tasks.place_red_in_green:PlaceRedInGreen",
    "align-box-corner": "etn.tasks.align_box_corner:AlignBoxCorner",
    "stack-block-pyramid": "etn.tasks.stack_block_pyramid:StackBlockPyramid",
    "towers-of-hanoi": "etn.tasks.towers_of_hanoi:TowersOfHanoi",
    "assembling-kits": "etn.tasks.assembling_kits:AssemblingKits",
    "packing-boxes": "etn.tasks.packing_boxes:PackingBoxes",
    "palletizing-boxes": "etn.tasks.palletizing_boxes:PalletizingBoxes",
    "manipulating-rope": "etn.tasks.manipulating_rope:ManipulatingRope",
    "sweeping-piles": "etn.tasks.sweeping_piles:SweepingPiles",
    # The paper's parallel-jaw gripper variants (Table 2).
    "block-insertion-gripper": "etn.tasks.gripper_variants:BlockInsertionGripper",
    "place-red-in-green-gripper": "etn.tasks.gripper_variants:PlaceRedInGreenGripper",
    "align-box-corner-gripper": "etn.tasks.gripper_variants:AlignBoxCornerGripper",
    "stack-block-pyramid-gripper": "etn.tasks.gripper_variants:StackBlockPyramidGripper",
    "palletizing-boxes-gripper": "etn.tasks.gripper_variants:PalletizingBoxesGripper",
    # Goal-conditioned tasks (the paper's Table 3): the target is shown by a goal image.
    "goal-block-insertion": "etn.tasks.goal_block_insertion:GoalBlockInsertion",
    "goal-block-pyramid": "etn.tasks.goal_block_pyramid:GoalBlockPyramid",
    "goal-cable-align": "etn.tasks.goal_cable_align:GoalCableAlign",
    "goal-four-blocks": "etn.tasks.goal_four_blocks:GoalFourBlocks",
}


def task_names() -> list[str]:
    """The registered task names, e.g. ``"block-insertion"``."""
    return list(TASKS)


def task_class(name: str):
    """The :class:`etn.tasks.base.Task` subclass of ``name``; ``ValueError`` listing the valid names."""
    if not isinstance(name, str) or name not in TASKS:
        raise ValueError(f"unknown task {name!r}; valid tasks: {', '.join(TASKS)}")
    module, _, cls = TASKS[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def make_task(name: str):
    """A fresh task object for ``name``; ``ValueError`` listing the valid names otherwise."""
    return task_class(name)()
