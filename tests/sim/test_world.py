"""World: registry, settling, independent clients."""

import numpy as np
import pytest

from etn.sim import World, box


@pytest.fixture(scope="module")
def scene_world():
    world = World(effector=None)
    yield world
    world.close()


def test_registry_and_pose(scene_world):
    w = scene_world
    w.reset()
    a = box(w, (0.02, 0.02, 0.02), (0.4, 0.1))
    f = box(w, (0.05, 0.05, 0.01), (0.6, -0.2), fixed=True)
    assert w.rigid_ids == [a] and w.fixed_ids == [f]
    assert w.kind(a) == "rigid" and w.kind(f) == "fixed"
    pos, quat = w.pose(a)
    assert pos.shape == (3,) and quat.shape == (4,)
    np.testing.assert_allclose(pos, [0.4, 0.1, 0.02], atol=1e-9)
    with pytest.raises(ValueError):
        w.add_body(a, "liquid")
    w.reset()
    assert w.rigid_ids == [] and w.fixed_ids == []


def test_settle_drops_block_onto_table(scene_world):
    w = scene_world
    w.reset()
    a = box(w, (0.02, 0.02, 0.02), (0.5, 0.0, 0.15), yaw=0.3)
    assert w.settle(max_steps=2000)
    pos, _ = w.pose(a)
    assert abs(pos[2] - 0.02) < 1e-3  # resting on the table, exact height
    assert w.steps < 2000


def test_settle_is_bounded(scene_world):
    w = scene_world
    w.reset()
    box(w, (0.02, 0.02, 0.02), (0.5, 0.0, 0.25))
    assert w.settle(max_steps=5) is False  # still falling after 5 steps
    assert w.steps == 5


def test_two_worlds_are_independent():
    w1, w2 = World(effector=None), World(effector=None)
    try:
        a = box(w1, (0.02, 0.02, 0.02), (0.5, 0.0, 0.2))
        box(w2, (0.03, 0.03, 0.03), (0.3, 0.3))
        z2 = w2.pose(w2.rigid_ids[0])[0][2]
        w1.step(100)
        assert w1.pose(a)[0][2] < 0.2 - 0.01  # fell in w1
        assert w2.steps == 0 and w2.pose(w2.rigid_ids[0])[0][2] == z2  # w2 untouched
        assert w1.p._client != w2.p._client
    finally:
        w1.close()
        w2.close()
