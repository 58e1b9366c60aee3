"""Scenes: seeded, reproducible, collision-free, with the facts file's contents."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from tasks_helpers import body_poses, build, scene_world

from etn.sim import shapes
from etn.sim.drag import pick_drag
from etn.sim.primitives import pick_place
from etn.sim.push import push
from etn.tasks import TASKS, make_task, task_class, task_names
from etn.tasks.base import Task, footprint_radius

ALL = task_names()
#: Scenes that are at rest, apart and on the table as built. Not: towers-of-hanoi (the disks
#: rest on each other), palletizing-boxes (the boxes wait out of sight), manipulating-rope
#: and goal-cable-align (the rope collapses from a column); tests/tasks/test_tasks_more.py and
#: test_goal_tasks.py check those.
STATIC = [n for n in ALL if n.removesuffix("-gripper") not in
          ("towers-of-hanoi", "palletizing-boxes", "manipulating-rope", "goal-cable-align")]


@pytest.fixture(scope="module")
def world():
    w = scene_world()
    yield w
    w.close()


def test_registry_names_and_limits():
    # the variants: tests/tasks/test_gripper_tasks.py; the goal-conditioned tasks: test_goal_tasks.py
    ravens = [n for n in ALL if not n.endswith("-gripper") and not n.startswith("goal-")]
    assert ravens == ["block-insertion", "place-red-in-green", "align-box-corner", "stack-block-pyramid",
                      "towers-of-hanoi", "assembling-kits", "packing-boxes", "palletizing-boxes", "manipulating-rope",
                      "sweeping-piles"]
    limits = {name: make_task(name).max_steps for name in ravens}
    assert limits == {"block-insertion": 3, "place-red-in-green": 10, "align-box-corner": 3,
                      "stack-block-pyramid": 12, "towers-of-hanoi": 14, "assembling-kits": 10, "packing-boxes": 20,
                      "palletizing-boxes": 30, "manipulating-rope": 20, "sweeping-piles": 20}
    special = {"manipulating-rope": ("suction", pick_drag), "sweeping-piles": ("spatula", push)}
    for name in ravens:
        task = make_task(name)
        assert isinstance(task, Task) and task.name == name and type(task) is task_class(name)
        assert (task.effector, task.primitive) == special.get(name, ("suction", pick_place))
    assert set(TASKS) == set(ALL)


def test_unknown_task_lists_valid_names():
    with pytest.raises(ValueError) as err:
        make_task("block-insertionn")
    with pytest.raises(ValueError):
        make_task(None)
    message = str(err.value)
    assert "block-insertionn" in message
    for name in ALL:
        assert name in message


@pytest.mark.parametrize("name", ALL)
def test_same_seed_same_scene_different_seed_differs(world, name):
    task = make_task(name)
    build(world, task, 7)
    first = body_poses(world)
    build(world, task, 7)
    assert body_poses(world) == first  # exactly equal
    build(world, task, 9)
    assert body_poses(world) != first


def test_scene_uses_only_the_given_generator(world):
    task = make_task("place-red-in-green")
    np.random.seed(0)
    build(world, task, 11)
    first = body_poses(world)
    np.random.seed(1)  # the global RNG must not matter
    build(world, task, 11)
    assert body_poses(world) == first


@pytest.mark.parametrize("name", STATIC)
def test_scene_bodies_do_not_overlap(world, name):
    task = make_task(name)
    p = world.p
    for seed in range(1, 16, 2):
        world.reset()
        task.reset(world, np.random.default_rng(seed))
        before = body_poses(world)
        world.settle()
        after = body_poses(world)
        for body in world.rigid_ids:  # nothing was pushed away by an overlap
            assert np.allclose(before[body][:3], after[body][:3], atol=2e-3), (name, seed, body)
        bodies = world.rigid_ids + world.fixed_ids
        for a, b in itertools.combinations(bodies, 2):
            assert not p.getContactPoints(a, b), (name, seed, a, b)
        for body in world.rigid_ids:  # inside the workspace
            x, y = after[body][:2]
            assert 0.25 < x < 0.75 and -0.5 < y < 0.5


def test_place_red_in_green_contents(world):
    task = make_task("place-red-in-green")
    counts = set()
    for seed in range(1, 40, 2):
        build(world, task, seed)
        (goal,) = task.goals
        n_blocks, n_bowls = goal.matches.shape
        assert 1 <= n_blocks <= n_bowls <= 3 and goal.matches.all() and goal.pos_eps == 0.05
        assert goal.symmetries == [0.0] * n_blocks
        n_fixed = len(world.fixed_ids)
        assert n_fixed == n_bowls  # goal bowls are fixed, distractor bowls movable
        assert len(world.rigid_ids) - n_blocks <= 10
        counts.add((n_blocks, n_bowls))
    assert {(1, 1), (1, 3), (3, 3)} <= counts


def test_align_box_corner_sizes(world):
    task = make_task("align-box-corner")
    for seed in range(1, 20, 2):
        build(world, task, seed)
        (box,) = task.goals[0].objects
        extent = world.p.getCollisionShapeData(box, -1)[0][3]
        assert 0.05 <= extent[0] <= 0.15 and 0.05 <= extent[1] <= 0.15 and 0.01 <= extent[2] <= 0.06
        assert len(task.goals[0].targets) == 4 and task.goals[0].matches.shape == (1, 4)


def test_stack_block_pyramid_goals(world):
    task = make_task("stack-block-pyramid")
    build(world, task, 1)
    assert [len(g.objects) for g in task.goals] == [3, 2, 1]
    assert [g.max_reward for g in task.goals] == pytest.approx([1 / 2, 1 / 3, 1 / 6])
    assert all(s == pytest.approx(np.pi / 2) for g in task.goals for s in g.symmetries)


def test_shapes_fit():
    """The L block fits its slot with clearance; movable shapes are centred on their centroid."""
    parts = shapes.ell_parts()
    volumes = np.array([p.volume for p in parts])
    centroid = (np.array([p.offset for p in parts]) * volumes[:, None]).sum(0) / volumes.sum()
    assert np.allclose(centroid[:2], 0, atol=1e-12)
    assert footprint_radius(shapes.ell_fixture_parts()) > footprint_radius(parts)
