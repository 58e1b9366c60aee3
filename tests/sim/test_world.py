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


def test_a_body_of_more_parts_than_pybullet_keeps_is_refused(scene_world):
    """PyBullet keeps 16 shapes of a compound and silently drops the rest (a bowl of 17 parts
    lost a wall); make_body says so instead."""
    from etn.sim.objects import MAX_PARTS, Box, make_body

    w = scene_world
    w.reset()
    parts = [Box((0.002, 0.002, 0.002), (0.005 * i, 0.0, 0.0)) for i in range(MAX_PARTS)]
    body = make_body(w, parts, (0.5, 0.0), fixed=True)
    assert len(w.p.getVisualShapeData(body)) == len(w.p.getCollisionShapeData(body, -1)) == MAX_PARTS
    with pytest.raises(ValueError, match="at most 16 parts"):
        make_body(w, parts + parts[:1], (0.5, 0.2))
    with pytest.raises(ValueError, match="at most 16 visual_parts"):
        make_body(w, parts[:2], (0.5, 0.2), visual_parts=parts + parts[:1])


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


def _scripted_episode(world, a, b, turn):
    """Reset, a block at ``a``, settle, carry it to ``b`` turning it, settle: the final pose."""
    world.reset()
    block = box(world, (0.02, 0.02, 0.02), a, yaw=0.4)
    fixture = box(world, (0.05, 0.01, 0.02), (b[0] + 0.1, b[1]), fixed=True)
    world.settle()
    ok, reason = world.pick_place((a[0], a[1], 0.0), (b[0], b[1], turn))
    assert ok and reason == "placed", reason
    world.settle()
    return world.steps, world.pose(block), (block, fixture)


def test_reset_keeps_the_robot_and_replays_episodes_exactly():
    fresh, reused = World(), World()
    try:
        p = reused.p
        robot_body, home = reused.robot.body, reused.robot.joints()
        _scripted_episode(reused, (0.6, -0.3), (0.35, 0.25), 2.5)  # some history first
        reused.reset()
        # Only the ground, the pedestal, the robot and its cup remain, the cup's mount
        # being the only constraint; the robot is the same body, at home and at rest.
        assert p.getNumBodies() == 4 and p.getNumConstraints() == 1
        assert reused.robot.body == robot_body and reused.rigid_ids == [] and reused.steps == 0
        np.testing.assert_array_equal(reused.robot.joints(), home)
        assert max(abs(s[1]) for s in p.getJointStates(robot_body, range(7))) == 0.0
        # The same episode in a fresh world and in the reused one: bit for bit.
        first = _scripted_episode(fresh, (0.45, 0.2), (0.6, -0.25), -1.2)
        second = _scripted_episode(reused, (0.45, 0.2), (0.6, -0.25), -1.2)
        assert first[0] == second[0] and first[2] == second[2]
        for u, v in zip(first[1], second[1]):
            np.testing.assert_array_equal(u, v)
    finally:
        fresh.close()
        reused.close()


def test_reused_world_is_rebuilt_now_and_then_without_changing_episodes():
    world = World()
    world.REBUILD_EVERY = 2
    try:
        results = [_scripted_episode(world, (0.45, 0.2), (0.6, -0.25), -1.2) for _ in range(4)]
        assert world.rebuilds == 1  # resets 1, 2 kept the robot, 3 rebuilt, 4 kept it
        for steps, pose, ids in results[1:]:
            assert (steps, ids) == results[0][0::2]
            for u, v in zip(pose, results[0][1]):
                np.testing.assert_array_equal(u, v)
    finally:
        world.close()


def test_building_a_world_prints_nothing_on_stdout(capfd):
    # pybullet's C code prints "argv[0]=" per client; commands end with a key=value line.
    from etn.sim.world import World

    capfd.readouterr()
    w = World()
    w.close()
    assert capfd.readouterr().out == ""


def test_chaotic_scene_does_not_depend_on_what_the_world_simulated_before():
    """The rope collapses from a column (chaotic): a reused world must still play a seed as a
    fresh one does, which needs PyBullet's sorted overlapping pairs."""
    from etn.env import EtnEnv

    def bead_states(env):
        p = env.world.p
        return np.array([sum(p.getBasePositionAndOrientation(b), ()) for b in env.world.rigid_ids])

    fresh, reused = EtnEnv("manipulating-rope"), EtnEnv("manipulating-rope")
    try:
        reused.reset(seed=1)
        reused.step(reused.oracle_action())
        fresh.reset(seed=5)
        reused.reset(seed=5)
        np.testing.assert_array_equal(bead_states(fresh), bead_states(reused))
    finally:
        fresh.close()
        reused.close()


def test_contact_threshold_is_set_again_after_another_client_changes_it():
    """PyBullet's contact-breaking threshold is process-wide (one Bullet global for every
    client): a reset must set ours again, or a seed's scene would depend on what another
    world (the Ravens model, which runs under Bullet's 2 cm) last set."""
    from etn.env import EtnEnv
    from etn.sim.world import CONTACT_THRESHOLD

    def bead_states(env):
        p = env.world.p
        return np.array([sum(p.getBasePositionAndOrientation(b), ()) for b in env.world.rigid_ids])

    env, other = EtnEnv("manipulating-rope"), World(effector=None)
    try:
        env.reset(seed=5)
        ours = bead_states(env)
        other.p.setPhysicsEngineParameter(contactBreakingThreshold=0.02)
        env.reset(seed=5)
        np.testing.assert_array_equal(bead_states(env), ours)
        # ... and the threshold matters: the same scene under Bullet's default differs.
        other.p.setPhysicsEngineParameter(contactBreakingThreshold=0.02)
        original = env.world.p.setPhysicsEngineParameter
        env.world.p.setPhysicsEngineParameter = lambda **kw: original(
            **{k: v for k, v in kw.items() if k != "contactBreakingThreshold"})
        env.reset(seed=5)
        assert np.abs(bead_states(env) - ours).max() > 1e-6
        assert CONTACT_THRESHOLD < 0.02
    finally:
        env.close()
        other.close()
