"""The rest of Ravens-10: towers-of-hanoi, assembling-kits, packing-boxes, palletizing-boxes,
manipulating-rope. Scenes, metrics (bodies teleported onto or next to their targets), the
palletizing spawns, and a few oracle episodes with the robot."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tasks_helpers import build, inside, scene_world, self_overlap, teleport

from etn.demos import make_demo_env, run_episode
from etn.env import EtnEnv
from etn.sim import kit_shapes, shapes
from etn.sim.objects import Box, Cylinder
from etn.tasks import make_task
from etn.tasks.base import planar_pose
from etn.tasks.packing_boxes import INSET, MARGIN, MIN_SIDE, kd_partition
from etn.tasks.palletizing_boxes import BOX_SIZE, PALLET_POSE, ZONE_SIZE
from etn.tasks.towers_of_hanoi import hanoi_moves


@pytest.fixture(scope="module")
def world():
    w = scene_world()
    yield w
    w.close()


def put(world, task, body, target, dx=0.0, dyaw=0.0, z=0.3):
    """Teleport ``body`` to planar ``target`` (+ offsets), held high (the metrics ignore z)."""
    teleport(world, body, target[0] + dx, target[1], target[2] + dyaw, z=z)
    return task.reward(world)


# ------------------------------------------------------------------ towers-of-hanoi
def test_hanoi_goals_follow_the_optimal_solution(world):
    assert hanoi_moves(3) == [(0, 2), (1, 1), (0, 1), (2, 2), (0, 0), (1, 2), (0, 2)]
    task = make_task("towers-of-hanoi")
    build(world, task, 1)
    assert len(task.goals) == 7
    assert [g.max_reward for g in task.goals] == pytest.approx([1 / 7] * 7)
    assert all(g.symmetries == [0.0] and g.pos_eps == 0.01 for g in task.goals)
    assert [g.objects[0] for g in task.goals] == [task.disks[d] for d, _ in hanoi_moves(3)]
    peg0 = task.goals[4].targets[0]  # the smallest disk's 5th move is back to peg 0
    for disk in task.disks:  # all three start on peg 0, stacked
        assert np.hypot(*(planar_pose(world, disk)[:2] - peg0[:2])) < 0.004


def test_hanoi_reward_in_order(world):
    task = make_task("towers-of-hanoi")
    build(world, task, 3)
    goals = list(task.goals)
    small, medium = task.disks[0], task.disks[1]
    # Out of order: the medium disk to its first peg earns nothing yet.
    assert put(world, task, medium, goals[1].targets[0], z=0.5)[0] == 0.0
    assert put(world, task, small, goals[0].targets[0], dx=0.011)[0] == 0.0  # 1.1 cm off
    reward, info = put(world, task, small, goals[0].targets[0], dx=0.009, dyaw=2.0)
    assert reward == pytest.approx(1 / 7) and info["goals_left"] == 6
    # The medium disk already sits on its peg: the next reward call banks the second goal.
    assert task.reward(world)[0] == pytest.approx(1 / 7)
    for goal in goals[2:]:
        assert put(world, task, goal.objects[0], goal.targets[0], z=0.2 + 0.1 * len(task.goals))[0] == \
            pytest.approx(1 / 7)
    assert task.done() and task.total == pytest.approx(1.0)


def test_hanoi_disk_slides_down_a_peg(world):
    task = make_task("towers-of-hanoi")
    build(world, task, 5)
    peg2 = task.goals[0].targets[0]
    for k, disk in enumerate(reversed(task.disks)):  # each disk dropped over peg 2 slides down it
        teleport(world, disk, peg2[0], peg2[1], 0.3, z=0.12 + 0.03 * k)
    world.settle()
    heights = sorted(world.pose(d)[0][2] for d in task.disks)
    t = shapes.HANOI_DISK_THICKNESS
    assert heights == pytest.approx([shapes.HANOI_BASE[2] + t * (k + 0.5) for k in range(3)], abs=3e-3)
    for disk in task.disks:
        assert np.hypot(*(planar_pose(world, disk)[:2] - peg2[:2])) < shapes.HANOI_HOLE - shapes.HANOI_PEG_RADIUS + 1e-3


# ------------------------------------------------------------------ assembling-kits
def test_kit_shapes_symmetries_sizes_and_centres():
    assert len(kit_shapes.SHAPES) == 20
    assert kit_shapes.SPLITS == {"train": tuple(range(14)), "test": tuple(range(14, 20))}
    assert len({name for name, _, _ in kit_shapes.SHAPES}) == 20
    for name, parts, symmetry in kit_shapes.SHAPES:
        assert kit_shapes.outline_radius(parts) <= kit_shapes.MAX_RADIUS, name
        volumes = np.array([p.volume for p in parts])
        com = (np.array([p.offset for p in parts]) * volumes[:, None]).sum(0) / volumes.sum()
        assert np.allclose(com, 0.0, atol=1e-9), name
        assert all(isinstance(p, (Box, Cylinder)) and p.offset[2] == 0 for p in parts)
        if symmetry == 0:  # round: any turn maps it onto itself
            assert min(self_overlap(parts, a) for a in np.linspace(0.1, 3.0, 7)) > 0.93, name
        elif name != "triangle":  # (Ravens declares its isosceles triangle 2 pi / 3 symmetric: test_ravens_kits.py)
            # turning by the symmetry maps it onto itself, a smaller turn does not
            assert self_overlap(parts, symmetry) > 0.97, name
            assert self_overlap(parts, symmetry / 2) < 0.93, name


def test_kit_split_shapes_by_mode(world):
    task = make_task("assembling-kits")
    for mode, allowed in (("train", set(range(14))), ("test", set(range(14, 20)))):
        task.mode = mode
        seen = set()
        for seed in range(1, 12, 2):
            build(world, task, seed)
            assert len(task.shape_indices) == 5 and set(task.shape_indices) <= allowed
            seen |= set(task.shape_indices)
        assert len(seen) >= 4
    task.mode = "validation"
    with pytest.raises(ValueError, match="mode"):
        build(world, task, 1)


def test_kit_reward_same_shape_and_symmetry(world):
    task = make_task("assembling-kits")
    task.mode = "train"
    seed = next(s for s in range(1, 99, 2) if (build(world, task, s),
                                              len(set(task.shape_indices)) < 5)[1])  # a repeated shape
    goal = task.goals[0]
    k = task.shape_indices
    i = next(i for i in range(5) if k.count(k[i]) > 1)
    j = next(j for j in range(5) if j != i and k[j] == k[i])  # another slot of the same shape
    other = next(j for j in range(5) if k[j] != k[i])
    body, symmetry = goal.objects[i], goal.symmetries[i]
    assert put(world, task, body, goal.targets[other])[0] == 0.0  # a silhouette of another shape
    assert put(world, task, body, goal.targets[j], dx=0.011)[0] == 0.0
    turn = symmetry if symmetry else 1.0  # a whole period of its symmetry: still a match
    assert put(world, task, body, goal.targets[j], dx=0.009, dyaw=turn + math.radians(14))[0] == pytest.approx(0.2)
    if symmetry:
        assert put(world, task, body, goal.targets[j], dyaw=math.radians(16))[0] == pytest.approx(-0.2)
    build(world, task, seed)
    goal = task.goals[0]
    for n, (body, target) in enumerate(zip(goal.objects, goal.targets)):
        reward, _ = put(world, task, body, target, z=0.3 + 0.05 * n)
        assert reward == pytest.approx(0.2)
    assert task.done()


# ------------------------------------------------------------------ packing-boxes
def test_kd_partition_tiles_the_container():
    rng = np.random.default_rng(0)
    for _ in range(200):
        size = rng.uniform(0.05, 0.3, 2)
        inner = size / 2 - INSET
        cells = kd_partition(rng, -inner, inner)
        for lo, hi in cells:  # inside the floor; each side uncut or at least MIN_SIDE - MARGIN / 2 (Ravens)
            assert (lo >= -inner - 1e-12).all() and (hi <= inner + 1e-12).all()
            for side, full in zip(hi - lo, 2 * inner):
                assert side >= MIN_SIDE - MARGIN / 2 - 1e-12 or side == pytest.approx(full)
            assert (hi - lo <= 2 * MIN_SIDE + 1e-12).all()  # longer sides are cut
        for a in range(len(cells)):  # apart by at least the margin along some axis
            for b in range(a + 1, len(cells)):
                (la, ha), (lb, hb) = cells[a], cells[b]
                assert np.maximum(lb - ha, la - hb).max() >= MARGIN - 1e-9
        # Together with the gaps they fill the floor: no part is left over.
        area = sum(np.prod(hi - lo) for lo, hi in cells)
        assert area <= np.prod(2 * inner) and (len(cells) > 1 or area == pytest.approx(np.prod(2 * inner)))


def test_packing_zone_reward(world):
    task = make_task("packing-boxes")
    for seed in (1, 3, 5, 7):
        build(world, task, seed)
        goal = task.goals[0]
        sx, sy = goal.zone_size
        assert 0.05 <= sx <= 0.3 and 0.05 <= sy <= 0.3 and goal.metric == "zone"
        boxes = goal.objects
        assert len(boxes) >= 1 and np.array_equal(goal.matches, np.eye(len(boxes), dtype=bool))
        assert task.goal_score(world, goal) == 0.0  # all scattered outside
        # Every box on its slot: all points inside. Then one pulled out: partial credit.
        for box, target in zip(boxes, goal.targets):
            teleport(world, box, *target, z=0.2)  # held up, but below the zone's 0.3 m top
        assert task.goal_score(world, goal) == pytest.approx(1.0)
        if len(boxes) > 1:
            teleport(world, boxes[0], 0.3, 0.45, 0.0, z=0.2)
            assert 0.0 < task.goal_score(world, goal) < 1.0


def test_packing_slots_fit_the_container(world):
    task = make_task("packing-boxes")
    build(world, task, 9)
    goal = task.goals[0]
    for box, target in zip(goal.objects, goal.targets):  # physically: they fit side by side
        teleport(world, box, *target, z=task.sizes[box][2] / 2 + 0.003)  # just above the floor
    world.settle()
    for box, target in zip(goal.objects, goal.targets):
        assert np.hypot(*(planar_pose(world, box)[:2] - target[:2])) < 2e-3
    assert task.goal_score(world, goal) == pytest.approx(1.0)


# ------------------------------------------------------------------ palletizing-boxes
def test_pallet_slots_and_spawning(world):
    task = make_task("palletizing-boxes")
    build(world, task, 1)
    goal = task.goals[0]
    assert len(task.slots) == 18 and len(goal.objects) == 18 and goal.metric == "zone"
    assert np.allclose(goal.zone_pose, PALLET_POSE) and goal.zone_size == ZONE_SIZE
    assert BOX_SIZE == pytest.approx((0.09, 0.0567, 0.0567), abs=1e-3)
    yaws = [s[3] for s in task.slots]
    assert yaws == [math.pi / 2] * 6 + [0.0] * 6 + [math.pi / 2] * 6  # layers transposed, Ravens' first
    spawned = [b for b in task.boxes if task._in_spawn_area(world, b)]
    assert len(spawned) == 1 and len(task.waiting) == 17
    pos = world.pose(spawned[0])[0]
    assert np.allclose(pos[:2], (0.5, -0.25), atol=0.01) and pos[2] < 0.04  # it fell onto the table
    assert not task.after_step(world)  # still in the spawn area: nothing new
    totals = []
    for k, slot in enumerate(task.slots):
        box = next(b for b in task.boxes if task._in_spawn_area(world, b))
        teleport(world, box, slot[0], slot[1], slot[3] + math.pi * (k % 2), z=slot[2] + 0.002)
        world.settle()
        task.reward(world)
        totals.append(task.total)
        spawned = task.after_step(world)
        assert spawned == (k < 17)
        world.settle()
    assert totals == pytest.approx([(k + 1) / 18 for k in range(18)], abs=1e-6)
    assert task.done() and not task.goals


def test_pallet_spawns_are_seeded(world):
    task = make_task("palletizing-boxes")
    runs = []
    for _ in range(2):
        build(world, task, 7)
        poses = []
        for slot in task.slots[:3]:
            box = next(b for b in task.boxes if task._in_spawn_area(world, b))
            poses.append(tuple(world.pose(box)[1]))
            teleport(world, box, slot[0], slot[1], slot[3], z=slot[2] + 0.002)
            world.settle()
            task.after_step(world)
            world.settle()
        runs.append(poses)
    assert runs[0] == runs[1] and len(set(runs[0])) == 3


def test_pallet_box_spawned_between_actions_lands_before_the_observation():
    """EtnEnv puts resting bodies to sleep before each motion, the waiting boxes too; a box
    spawned after the action must still fall onto the table, not hang asleep in the air."""
    env = EtnEnv("palletizing-boxes")
    try:
        env.reset(seed=1)
        for _ in range(2):
            obs, *_ = env.step(env.oracle_action())
            box = next(b for b in env.task.boxes if env.task._in_spawn_area(env.world, b))
            assert env.world.pose(box)[0][2] < BOX_SIZE[2] / 2 + 0.005
            # ... and the observation shows it there: nothing in the spawn half stands higher.
            spawn_half = obs["depth"][: obs["depth"].shape[0] // 2]
            assert spawn_half.max() < BOX_SIZE[2] + 0.005
    finally:
        env.close()


# ------------------------------------------------------------------ manipulating-rope
def test_rope_links_hold_through_drags():
    """The rope's world runs 10 solver iterations (ManipulatingRope.solver_iterations): its
    links still hold, neighbours staying about one spacing apart after the oracle's drags."""
    env = EtnEnv("manipulating-rope")
    try:
        env.reset(seed=3)
        assert env.world.p.getPhysicsEngineParameters()["numSolverIterations"] == 10
        for _ in range(2):
            env.step(env.oracle_action())
            pos = np.array([env.world.pose(b)[0] for b in env.task.goals[0].objects])
            assert np.linalg.norm(np.diff(pos, axis=0), axis=1).max() < shapes.BEAD_SPACING + 0.004
    finally:
        env.close()


def test_rope_targets_and_either_direction(world):
    task = make_task("manipulating-rope")
    build(world, task, 1)
    goal = task.goals[0]
    beads = goal.objects
    assert len(beads) == 20 and all(world.kind(b) == "rigid" for b in beads)
    assert goal.pos_eps == 0.02 and not goal.rotations and goal.symmetries == [0.0] * 20
    assert np.array_equal(goal.matches, (np.eye(20) + np.eye(20)[::-1]).astype(bool))
    steps = np.diff(goal.targets[:, :2], axis=0)
    assert np.allclose(np.hypot(steps[:, 0], steps[:, 1]), shapes.ROPE_LENGTH / 20)
    assert np.hypot(*(goal.targets[-1, :2] - goal.targets[0, :2])) == pytest.approx(shapes.ROPE_LENGTH * 19 / 20)
    # Neighbouring beads stay linked (about one spacing apart) after the fall.
    pos = np.array([world.pose(b)[0] for b in beads])
    assert np.linalg.norm(np.diff(pos, axis=0), axis=1).max() < shapes.BEAD_SPACING + 0.004
    # Beads laid in reverse order earn full credit, 1.9 cm off still counts, 2.1 cm does not.
    assert put(world, task, beads[0], goal.targets[19], dx=0.021)[0] == 0.0
    assert put(world, task, beads[0], goal.targets[19], dx=0.019)[0] == pytest.approx(0.05)
    for i, bead in enumerate(beads[1:], start=1):
        teleport(world, bead, *goal.targets[19 - i], z=0.3)
    assert task.reward(world)[0] == pytest.approx(0.95) and task.done()


# ------------------------------------------------------------------ oracles with the robot
@pytest.mark.parametrize("name, split, seed", [
    ("towers-of-hanoi", "test", 1), ("assembling-kits", "test", 1), ("assembling-kits", "train", 0),
    ("packing-boxes", "test", 5), ("manipulating-rope", "test", 3), ("palletizing-boxes", "test", 1)])
def test_oracle_solves(name, split, seed):
    env = make_demo_env(name, split)
    try:
        assert env.task.mode == split
        result = run_episode(env, seed)
    finally:
        env.close()
    assert result["total_reward"] > 0.99, result["rewards"]
    assert result["n_steps"] <= env.max_steps
