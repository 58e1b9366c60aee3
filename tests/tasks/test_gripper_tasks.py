"""The parallel-jaw gripper tasks: registration, oracle episodes (the object does not move
while it is grasped), and oracle actions through the network's action coding."""

import math

import numpy as np
import pytest

from etn.agents.actions import ActionCoder
from etn.env import EtnEnv
from etn.sim.grasp import grasp_place
from etn.tasks import make_task, task_names
from etn.tasks.base import planar_pose

GRIPPER_TASKS = ("block-insertion-gripper", "place-red-in-green-gripper", "align-box-corner-gripper",
                 "stack-block-pyramid-gripper", "palletizing-boxes-gripper")


def test_registered_as_gripper_variants():
    for name in GRIPPER_TASKS:
        task = make_task(name)
        suction = make_task(name[:-len("-gripper")])
        assert name in task_names() and task.name == name
        assert task.effector == "gripper" and task.primitive is grasp_place
        assert isinstance(task, type(suction)) and task.max_steps == suction.max_steps


def _watch_grasps(env, monkeypatch):
    """Record, for every grasp, how far the held object moved from its pose before the action."""
    grip = env.world.effector
    activate = grip.activate
    moves, before = [], {}

    def watched():
        held = activate()
        if held:
            pose = planar_pose(env.world, grip.held_id)
            ref = before[grip.held_id]
            moves.append((math.hypot(*(pose[:2] - ref[:2])),
                          abs((pose[2] - ref[2] + math.pi) % (2 * math.pi) - math.pi)))
        return held

    monkeypatch.setattr(grip, "activate", watched)

    def remember():
        before.clear()
        before.update({b: planar_pose(env.world, b) for b in env.world.rigid_ids})

    return moves, remember


@pytest.mark.parametrize("name, seeds", [
    ("block-insertion-gripper", (1, 3)),
    ("place-red-in-green-gripper", (1, 3)),
    ("align-box-corner-gripper", (1, 3)),
    ("stack-block-pyramid-gripper", (1, 3)),
])
def test_oracle_solves_and_objects_stay_put_while_grasped(name, seeds, monkeypatch):
    env = EtnEnv(name)
    try:
        moves, remember = _watch_grasps(env, monkeypatch)
        for seed in seeds:
            env.reset(seed=seed)
            total = 0.0
            for _ in range(env.max_steps):
                action = env.oracle_action()
                assert action is not None
                assert env.action_space.contains(action)
                remember()
                _, reward, terminated, truncated, info = env.step(action)
                assert info.get("motion") == "placed", info
                total += reward
                if terminated or truncated:
                    break
            assert total == pytest.approx(1.0, abs=0.01), (name, seed)
        assert moves and max(m[0] for m in moves) < 0.002 and max(m[1] for m in moves) < math.radians(2)
    finally:
        env.close()


@pytest.mark.slow
def test_palletizing_episode():
    """A whole palletizing-boxes-gripper episode (tests/test_env.py leaves it out: long)."""
    env = EtnEnv("palletizing-boxes-gripper")
    try:
        env.reset(seed=1)
        total, steps = 0.0, 0
        while True:
            action = env.oracle_action()
            assert action is not None
            _, reward, terminated, truncated, info = env.step(action)
            assert info.get("motion") == "placed", info
            total, steps = total + reward, steps + 1
            if steps == 6:  # the first layer, with the fingers between the boxes
                assert total == pytest.approx(6 / 18, abs=0.01)
            if terminated or truncated:
                break
        assert steps == 18 and total == pytest.approx(1.0, abs=0.01)
    finally:
        env.close()


def test_oracle_actions_survive_action_coding():
    """Oracle action -> labels (pick cell and angle bin, place cell and rotation bin) ->
    decoded action still solves block-insertion-gripper."""
    coder = ActionCoder(n_rotations=36, n_pick_angles=18)
    env = EtnEnv("block-insertion-gripper")
    try:
        for seed in (1, 3, 5):
            env.reset(seed=seed)
            action = env.oracle_action()
            pick, place = action["pick"], action["place"]
            pick_bin = coder.pick_bin(pick[2])
            place_bin = coder.place_bin(pick[2], place[2])
            assert 0 <= pick_bin < 18 and 0 <= place_bin < 36
            decoded = coder.decode(coder.pixel(pick[:2]), pick_bin, coder.pixel(place[:2]), place_bin)
            # Decoding undoes the coding to within a cell and half a bin (the pick modulo pi).
            assert np.hypot(*(np.subtract(decoded["pick"][:2], pick[:2]))) < 0.003
            assert abs((decoded["pick"][2] - pick[2] + math.pi / 2) % math.pi - math.pi / 2) <= math.pi / 36 + 1e-6
            _, reward, terminated, _, info = env.step({k: np.asarray(v, dtype=np.float32) for k, v in decoded.items()})
            assert terminated and reward == pytest.approx(1.0), (seed, info)
    finally:
        env.close()
