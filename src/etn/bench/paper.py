"""The published success rates our benchmark is compared with (facts, no code of theirs).

Huang, Wang, Tangri, Walters, Platt, *Leveraging Symmetries in Pick and Place*: its Table 1
(Ravens-10, suction), its parallel-jaw table and its goal-conditioned table. The rows of Form2Fit,
Conv-MLP and the GT-State MLPs in its Table 1 are those of Zeng et al., *Transporter Networks*
(CoRL 2020), Table 1. Entries are success rates in percent (the mean reward on 100 unseen test
episodes of the best checkpoint) at 1, 10, 100 and 1000 demonstrations (1, 10 and 100 for the
parallel-jaw and goal tables), keyed by our task and agent names.

``paper_value(task, agent, demos)`` is the one lookup; ``None`` where the papers have no number.
``group_size_value(task, agent, demos)``: the row of Huang et al.'s group-size ablation table.
"""

from __future__ import annotations

#: Demonstration counts of each table's columns.
DEMOS_TABLE1 = (1, 10, 100, 1000)
DEMOS_SMALL = (1, 10, 100)

#: Who measured each agent's row (for a report's source line).
SOURCES = {
    "equivariant": "Huang et al.",
    "transporter": "Huang et al.",
    "form2fit": "Zeng et al.",
    "conv-mlp": "Zeng et al.",
    "gt-state-mlp": "Zeng et al.",
    "gt-state-mlp-2step": "Zeng et al.",
    "equivariant-gripper": "Huang et al.",
    "transporter-gripper": "Huang et al.",
    "equivariant-goal-stack": "Huang et al.",
    "transporter-goal-stack": "Huang et al.",
    "transporter-goal-split": "Huang et al.",
}

# task -> agent -> values at DEMOS_TABLE1
_TABLE1 = {
    "block-insertion": {
        "equivariant": (100, 100, 100, 100), "transporter": (100, 100, 100, 100),
        "form2fit": (17.0, 19.0, 23.0, 29.0), "conv-mlp": (0.0, 5.0, 6.0, 8.0),
        "gt-state-mlp": (4.0, 52.0, 96.0, 99.0), "gt-state-mlp-2step": (6.0, 38.0, 95.0, 100),
    },
    "place-red-in-green": {
        "equivariant": (98.5, 100, 100, 100), "transporter": (84.5, 100, 100, 100),
        "form2fit": (83.4, 100, 100, 100), "conv-mlp": (0.0, 3.0, 25.5, 31.3),
        "gt-state-mlp": (0.0, 0.0, 3.0, 82.2), "gt-state-mlp-2step": (0.0, 0.0, 19.0, 92.8),
    },
    "towers-of-hanoi": {
        "equivariant": (88.1, 95.7, 100, 100), "transporter": (73.1, 83.9, 97.3, 98.1),
        "form2fit": (3.6, 4.4, 3.7, 7.0), "conv-mlp": (0.0, 1.0, 1.9, 2.1),
        "gt-state-mlp": (10.7, 10.7, 6.1, 5.3), "gt-state-mlp-2step": (22.0, 6.4, 5.6, 3.1),
    },
    "align-box-corner": {
        "equivariant": (41.0, 99.0, 100, 100), "transporter": (35.0, 85.0, 97.0, 98.0),
        "form2fit": (7.0, 2.0, 5.0, 16.0), "conv-mlp": (0.0, 2.0, 1.0, 1.0),
        "gt-state-mlp": (47.0, 29.0, 29.0, 59.0), "gt-state-mlp-2step": (49.0, 12.0, 43.0, 55.0),
    },
    "stack-block-pyramid": {
        "equivariant": (34.6, 80.0, 90.8, 95.1), "transporter": (13.3, 42.6, 56.2, 78.2),
        "form2fit": (19.7, 17.5, 18.5, 32.5), "conv-mlp": (0.0, 1.8, 1.7, 1.7),
        "gt-state-mlp": (0.0, 0.2, 1.3, 15.3), "gt-state-mlp-2step": (0.0, 0.8, 12.2, 17.5),
    },
    "palletizing-boxes": {
        "equivariant": (75.3, 98.9, 99.6, 99.6), "transporter": (63.2, 77.4, 91.7, 97.9),
        "form2fit": (21.6, 42.0, 52.1, 65.3), "conv-mlp": (31.4, 37.4, 34.6, 32.0),
        "gt-state-mlp": (0.6, 6.4, 30.2, 30.1), "gt-state-mlp-2step": (0.6, 9.6, 32.8, 37.5),
    },
    "assembling-kits": {
        "equivariant": (63.8, 90.6, 98.6, 100), "transporter": (28.4, 78.6, 90.4, 94.6),
        "form2fit": (3.4, 7.6, 24.2, 37.6), "conv-mlp": (0.0, 0.2, 0.2, 0.0),
        "gt-state-mlp": (0.0, 0.0, 1.2, 11.8), "gt-state-mlp-2step": (0.0, 0.0, 1.6, 4.4),
    },
    "packing-boxes": {
        "equivariant": (98.3, 99.4, 99.6, 100), "transporter": (56.8, 58.3, 72.1, 81.3),
        "form2fit": (29.9, 52.5, 62.3, 66.8), "conv-mlp": (0.3, 9.5, 12.6, 16.1),
        "gt-state-mlp": (7.1, 1.4, 33.6, 56.0), "gt-state-mlp-2step": (4.0, 3.5, 43.4, 57.1),
    },
    "manipulating-rope": {
        "equivariant": (31.0, 85.0, 92.3, 98.4), "transporter": (21.9, 73.2, 85.4, 92.1),
        "form2fit": (11.9, 38.8, 36.7, 47.7), "conv-mlp": (3.7, 6.6, 3.8, 10.8),
        "gt-state-mlp": (5.5, 11.5, 43.6, 47.4), "gt-state-mlp-2step": (6.0, 8.2, 41.5, 58.7),
    },
    "sweeping-piles": {
        "equivariant": (97.9, 99.5, 100, 100), "transporter": (52.4, 74.4, 71.5, 96.1),
        "form2fit": (13.2, 15.6, 26.7, 38.4), "conv-mlp": (28.2, 48.4, 44.9, 45.1),
        "gt-state-mlp": (7.2, 20.6, 63.2, 74.4), "gt-state-mlp-2step": (9.7, 21.4, 66.2, 73.9),
    },
}

# task -> agent -> values at DEMOS_SMALL
_GRIPPER = {
    "block-insertion-gripper": {"equivariant-gripper": (100, 100, 100), "transporter-gripper": (98.0, 100, 100)},
    "place-red-in-green-gripper": {"equivariant-gripper": (95.6, 100, 100), "transporter-gripper": (82.3, 94.8, 100)},
    "palletizing-boxes-gripper": {"equivariant-gripper": (96.1, 100, 100), "transporter-gripper": (84.2, 99.6, 100)},
    "align-box-corner-gripper": {"equivariant-gripper": (64.0, 99.0, 100), "transporter-gripper": (45.0, 85.0, 99.0)},
    "stack-block-pyramid-gripper": {"equivariant-gripper": (62.1, 85.6, 98.3),
                                    "transporter-gripper": (16.6, 63.3, 75.0)},
}

_GOAL = {
    "goal-block-insertion": {"equivariant-goal-stack": (100, 100, 100), "transporter-goal-stack": (100, 100, 100),
                             "transporter-goal-split": (99.0, 100, 100)},
    "goal-block-pyramid": {"equivariant-goal-stack": (51.3, 84.7, 86.5), "transporter-goal-stack": (9.8, 64.7, 72.5),
                           "transporter-goal-split": (3.3, 58.8, 67.7)},
    "goal-four-blocks": {"equivariant-goal-stack": (63.5, 87.3, 93.6), "transporter-goal-stack": (11.2, 24.1, 25.3),
                         "transporter-goal-split": (17.8, 27.3, 27.9)},
    "goal-cable-align": {"equivariant-goal-stack": (74.9, 89.4, 92.6), "transporter-goal-stack": (49.5, 78.7, 88.7),
                         "transporter-goal-split": (52.5, 84.4, 92.1)},
}

# Huang et al.'s "group size" table (C4 / C6 / C8 intermediate layers, light model, evaluated on 100
# test episodes every 1k steps): task -> demos -> agent -> (best success, SGD step of the best,
# success after 1k steps)
_GROUP_SIZE = {
    "block-insertion": {
        1: {"equivariant-c4": (100, 4000, 92.0), "equivariant": (100, 1000, 100), "equivariant-c8": (100, 1000, 100)},
        10: {"equivariant-c4": (100, 1000, 100), "equivariant": (100, 1000, 100), "equivariant-c8": (100, 1000, 100)},
    },
    "packing-boxes": {
        1: {"equivariant-c4": (98.3, 6000, 87.7), "equivariant": (99.6, 5000, 94.1),
            "equivariant-c8": (98.2, 6000, 97.2)},
        10: {"equivariant-c4": (99.4, 2000, 99.2), "equivariant": (99.8, 8000, 97.2),
             "equivariant-c8": (99.4, 6000, 98.8)},
    },
    "manipulating-rope": {
        1: {"equivariant-c4": (47.0, 6000, 28.0), "equivariant": (50.7, 7000, 39.0),
            "equivariant-c8": (40.2, 7000, 12.3)},
        10: {"equivariant-c4": (81.0, 1000, 81.0), "equivariant": (83.9, 4000, 70.9),
             "equivariant-c8": (79.9, 5000, 43.2)},
    },
}


def group_size_value(task: str, agent: str, demos: int) -> tuple[float, int, float] | None:
    """Huang et al.'s group-size ablation (agents ``equivariant-c4``, ``equivariant`` (C6),
    ``equivariant-c8``): (best success %, its SGD step, success % after 1000 steps), or None."""
    row = _GROUP_SIZE.get(task, {}).get(demos, {}).get(agent)
    return None if row is None else (float(row[0]), int(row[1]), float(row[2]))


#: Ravens-10 in the order of the paper's Table 1.
RAVENS_10 = tuple(_TABLE1)


def _table(task: str) -> tuple[dict, tuple[int, ...]] | None:
    for table, demos in ((_TABLE1, DEMOS_TABLE1), (_GRIPPER, DEMOS_SMALL), (_GOAL, DEMOS_SMALL)):
        if task in table:
            return table[task], demos
    return None


def paper_value(task: str, agent: str, demos: int) -> float | None:
    """The published success rate (%) of ``agent`` on ``task`` with ``demos`` demonstrations, or None.

    The ablation agents (``equivariant-pick``, ``-place``, ``-c4``, ``-c8``) have no Table 1 row.
    """
    found = _table(task)
    if found is None:
        return None
    rows, columns = found
    if agent not in rows or demos not in columns:
        return None
    return float(rows[agent][columns.index(demos)])


def task_order(task: str) -> int:
    """Position of ``task`` in the papers' tables (Table 1, then parallel-jaw, then goal); unknown last."""
    order = [*_TABLE1, *_GRIPPER, *_GOAL]
    return order.index(task) if task in order else len(order)
