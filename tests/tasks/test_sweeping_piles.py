"""sweeping-piles: the scene, the zone reward, the push oracle (planned and in the simulator)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pybullet
import pytest
from tasks_helpers import body_poses, build, scene_world, teleport

from etn import geometry
from etn.sim.push import END_BACK, START_BACK, push
from etn.tasks import make_task, task_class
from etn.tasks.base import Task
from etn.tasks.sweeping_piles import CUBE_GAP, N_CUBES, PILE_X, PILE_Y, ZONE_SIZE, SweepingPiles, in_zone, plan_push

ZONE = np.array([0.45, 0.3, 0.4])


@pytest.fixture(scope="module")
def world():
    w = scene_world()
    yield w
    w.close()


def test_task_declares_spatula_and_push():
    task = make_task("sweeping-piles")
    assert type(task) is task_class("sweeping-piles") is SweepingPiles
    assert task.max_steps == 20 and task.effector == "spatula" and task.primitive is push


def test_scene_is_seeded_and_as_in_ravens(world):
    task = make_task("sweeping-piles")
    build(world, task, 7)
    first = body_poses(world)
    build(world, task, 7)
    assert body_poses(world) == first
    build(world, task, 9)
    assert body_poses(world) != first
    for seed in (1, 3, 5):
        build(world, task, seed)
        (goal,) = task.goals
        assert len(goal.objects) == N_CUBES == len(world.rigid_ids) and goal.metric == "zone"
        assert goal.zone_size == ZONE_SIZE and len(world.fixed_ids) == 1  # the zone marker
        xy = np.array([world.pose(b)[0][:2] for b in goal.objects])
        z = np.array([world.pose(b)[0][2] for b in goal.objects])
        assert np.all((xy[:, 0] >= PILE_X[0]) & (xy[:, 0] <= PILE_X[1]))
        assert np.all((xy[:, 1] >= PILE_Y[0]) & (xy[:, 1] <= PILE_Y[1]))
        assert np.allclose(z, 0.005, atol=1e-4)  # at rest on the table
        gaps = [np.linalg.norm(a - b) for a, b in itertools.combinations(xy, 2)]
        assert min(gaps) >= CUBE_GAP - 1e-9
        assert not world.p.getContactPoints(goal.objects[0], world.fixed_ids[0])  # the zone has no collision
        # The zone lies on the table, clear of the pile.
        corners = np.array([[sx, sy] for sx in (-0.06, 0.06) for sy in (-0.06, 0.06)])
        c, s = math.cos(goal.zone_pose[2]), math.sin(goal.zone_pose[2])
        world_corners = corners @ np.array([[c, s], [-s, c]]) + goal.zone_pose[:2]
        assert np.all(world_corners >= geometry.BOUNDS[:2, 0]) and np.all(world_corners <= geometry.BOUNDS[:2, 1])
        assert not in_zone(xy, goal.zone_pose).any()
        reward, info = task.reward(world)
        assert reward == 0.0 and info["total"] == 0.0 and not task.done()


def test_reward_is_the_share_of_cubes_in_the_zone(world):
    task = make_task("sweeping-piles")
    build(world, task, 3)
    goal = task.goals[0]
    zone = goal.zone_pose
    rng = np.random.default_rng(0)

    def into_zone(body, margin=0.01):
        local = rng.uniform(-0.06 + margin, 0.06 - margin, 2)
        c, s = math.cos(zone[2]), math.sin(zone[2])
        x, y = zone[0] + c * local[0] - s * local[1], zone[1] + s * local[0] + c * local[1]
        teleport(world, body, x, y, 0.0, z=0.005 + 0.02 * (body % 3))

    for body in goal.objects[:10]:
        into_zone(body)
    assert task.goal_score(world, goal) == pytest.approx(Task.goal_score(task, world, goal))  # base metric
    reward, info = task.reward(world)
    assert reward == pytest.approx(10 / N_CUBES) and info["total"] == pytest.approx(0.2)
    # One cube just outside an edge counts for nothing; one back out costs its share.
    c, s = math.cos(zone[2]), math.sin(zone[2])
    teleport(world, goal.objects[10], zone[0] + c * 0.065, zone[1] + s * 0.065, 0.0)
    teleport(world, goal.objects[0], 0.7, -0.4, 0.0)
    reward, _ = task.reward(world)
    assert reward == pytest.approx(-1 / N_CUBES)
    assert task.goal_score(world, goal) == pytest.approx(Task.goal_score(task, world, goal))
    for body in goal.objects:
        into_zone(body)
    reward, info = task.reward(world)
    assert reward == pytest.approx(1 - 9 / N_CUBES) and info["goals_left"] == 0 and task.done()
    assert task.oracle(world, np.random.default_rng(0)) is None


def test_after_step_puts_resting_cubes_to_sleep(world):
    task = make_task("sweeping-piles")
    build(world, task, 5)
    p, cid = world.p, world.p._client
    cubes = task.goals[0].objects

    def wake(body, speed):
        p.changeDynamics(body, -1, activationState=pybullet.ACTIVATION_STATE_WAKE_UP)
        pybullet.resetBaseVelocity(body, [speed, 0, 0], [0, 0, 0], physicsClientId=cid)

    def still(body):
        return pybullet.getBaseVelocity(body, physicsClientId=cid)[0] == (0.0, 0.0, 0.0)

    wake(cubes[0], 0.001)  # nearly at rest; the pile wakes with it (overlapping bounding boxes)
    world.step(20)
    assert not all(still(b) for b in cubes)
    assert task.after_step(world) is False
    world.step(5)
    assert all(still(b) for b in cubes)  # asleep: not even gravity moves them
    teleport(world, cubes[1], 0.3, -0.45, 0.0)  # away from the pile
    world.settle()
    assert task.after_step(world) is False
    wake(cubes[1], 0.5)
    assert task.after_step(world) is False  # a moving cube is left awake
    world.step(5)
    assert np.linalg.norm(pybullet.getBaseVelocity(cubes[1], physicsClientId=cid)[0]) > 0.1
    assert all(still(b) for b in cubes[:1] + cubes[2:])


def test_plan_push_aims_into_the_zone_and_never_lands_on_a_cube():
    rng = np.random.default_rng(1)
    for trial in range(20):
        xy = np.column_stack([rng.uniform(*PILE_X, N_CUBES), rng.uniform(*PILE_Y, N_CUBES)])
        action = plan_push(xy, ZONE)
        pick, place = action["pick"].astype(float), action["place"].astype(float)
        lo, hi = geometry.BOUNDS[:2, 0], geometry.BOUNDS[:2, 1]
        assert np.all(pick[:2] >= lo) and np.all(pick[:2] <= hi) and np.all(place[:2] >= lo) and np.all(place[:2] <= hi)
        assert pick[2] == 0.0 and place[2] == 0.0
        u = (place[:2] - pick[:2]) / np.linalg.norm(place[:2] - pick[:2])
        to_zone = (ZONE[:2] - pick[:2]) / np.linalg.norm(ZONE[:2] - pick[:2])
        assert u @ to_zone > math.cos(math.radians(25))
        blade0, blade1 = pick[:2] - START_BACK * u, place[:2] - END_BACK * u
        assert in_zone(blade1[None], ZONE)[0] and not in_zone(blade0[None], ZONE)[0]
        # Where the blade sets down no cube is under it (blade 5 x 0.5 cm, cube half diagonal 7 mm).
        rel = xy - blade0
        along, side = rel @ u, rel @ np.array([-u[1], u[0]])
        assert not np.any((np.abs(along) < 0.0025 + 0.0071) & (np.abs(side) < 0.025 + 0.0071))
    # Everything in: no push; one cube out: it is pushed in, towards the zone.
    c, s = math.cos(ZONE[2]), math.sin(ZONE[2])
    local = rng.uniform(-0.05, 0.05, (N_CUBES, 2))
    xy = np.column_stack([ZONE[0] + c * local[:, 0] - s * local[:, 1], ZONE[1] + s * local[:, 0] + c * local[:, 1]])
    assert plan_push(xy, ZONE) is None
    xy[7] = (0.6, 0.0)
    action = plan_push(xy, ZONE)
    assert np.linalg.norm(action["pick"][:2] - xy[7]) < 0.03


@pytest.mark.slow
def test_oracle_solves_the_task_with_the_robot():
    from etn.env import make_env

    env = make_env("sweeping-piles")
    try:
        for seed in (1, 3):
            env.reset(seed=seed)
            total, steps = 0.0, 0
            while True:
                action = env.oracle_action()
                _, reward, terminated, truncated, info = env.step(action)
                assert "failure" not in info, info
                assert info["motion"] == "pushed"
                total += reward
                steps += 1
                if terminated or truncated:
                    break
            assert total == pytest.approx(1.0) and info["goals_left"] == 0 and steps <= 15, (seed, total, steps)
    finally:
        env.close()
