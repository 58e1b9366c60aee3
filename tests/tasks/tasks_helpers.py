"""Shared helpers of the task tests: scenes without a robot, teleporting bodies."""

from __future__ import annotations

import math

import numpy as np

from etn import geometry
from etn.sim.camera import render
from etn.sim.objects import Cylinder
from etn.sim.world import World
from etn.tasks.base import compose, inverse, planar_pose


def scene_world() -> World:
    """A world without a robot (fast) for scene and reward tests."""
    return World(effector=None)


def build(world, task, seed):
    world.reset()
    task.reset(world, np.random.default_rng(seed))
    world.settle()


def body_poses(world) -> dict[int, tuple]:
    return {b: tuple(np.concatenate(world.pose(b)).tolist()) for b in world.rigid_ids + world.fixed_ids}


def teleport(world, body, x, y, yaw, z=None):
    """Put ``body`` at planar pose (x, y, yaw), at height ``z`` (default: its current z)."""
    pos, _ = world.pose(body)
    z = pos[2] if z is None else z
    world.p.resetBasePositionAndOrientation(body, [x, y, z], world.p.getQuaternionFromEuler([0, 0, yaw]))
    world.p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])


def virtual_pick_place(world, action) -> int:
    """The ideal pick-and-place: the body under the pick point moves rigidly with the
    tool (turning by place.theta - pick.theta about the pick point) and is dropped
    from just above whatever lies under its new footprint. Returns the body id."""
    seg = render(world)["segmentation"]
    body = int(seg[geometry.world_to_pixel(action["pick"][:2])])
    assert body in world.rigid_ids, f"nothing pickable under {action['pick']}"
    pick, place = np.asarray(action["pick"], float), np.asarray(action["place"], float)
    pose = compose(place, compose(inverse(pick), planar_pose(world, body)))
    half_height = world.pose(body)[0][2]  # it rests on the table before the pick
    teleport(world, body, pose[0], pose[1], pose[2], z=10.0)  # out of the camera's view
    view = render(world)
    u, v = geometry.world_to_pixel(pose[:2])
    below = view["depth"][max(u - 6, 0):u + 7, max(v - 6, 0):v + 7].max()
    teleport(world, body, pose[0], pose[1], pose[2], z=below + half_height + 0.002)
    world.settle()
    return body


def run_virtual_oracle(world, task, seed, max_steps=None) -> float:
    """Oracle episode with :func:`virtual_pick_place`; returns the total reward."""
    build(world, task, seed)
    rng = np.random.default_rng([seed, 1])
    total = 0.0
    for _ in range(max_steps or task.max_steps):
        action = task.oracle(world, rng)
        if action is None:
            break
        virtual_pick_place(world, action)
        delta, _ = task.reward(world)
        total += delta
        if task.done():
            break
    return total


def yaw_deg(d):
    return math.radians(d)


def inside(parts, pts) -> np.ndarray:
    """Which of the points ``pts`` (N, 2) lie in some part (Box or Cylinder) of ``parts``."""
    hit = np.zeros(len(pts), dtype=bool)
    for p in parts:
        d = pts - np.asarray(p.offset[:2])
        if isinstance(p, Cylinder):
            hit |= np.hypot(d[:, 0], d[:, 1]) <= p.radius
            continue
        c, s = math.cos(p.yaw), math.sin(p.yaw)
        lx, ly = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        hit |= (np.abs(lx) <= p.half_extents[0]) & (np.abs(ly) <= p.half_extents[1])
    return hit


def self_overlap(parts, angle: float, samples: int = 161) -> float:
    """IoU of a shape's outline with itself turned by ``angle``, on a ``samples`` x ``samples``
    grid over +-5 cm."""
    g = np.linspace(-0.05, 0.05, samples)
    pts = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    c, s = math.cos(-angle), math.sin(-angle)
    a, b = inside(parts, pts), inside(parts, pts @ np.array([[c, s], [-s, c]]))
    return (a & b).sum() / (a | b).sum()
