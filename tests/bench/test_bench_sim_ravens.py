"""The simulator benchmark's side-by-side Ravens cost model, on the real environment."""

from __future__ import annotations

import io
import sys
from pathlib import Path

try:
    import etn  # noqa: F401
except ImportError:  # run from the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))

import numpy as np
import pytest
from rich.console import Console

from etn.bench import sim


@pytest.mark.slow
def test_ravens_model_runs_beside_our_episodes():
    result = sim.run("block-insertion", 1, ravens_episodes=1)
    assert result["success_rate"] == 1.0 and result["mean_sim_steps"] > 0
    assert result["ravens_model_episodes"] == 1
    assert result["ravens_model_obs_per_episode"] == 2  # after reset() and after the one step
    assert result["ravens_model_success_rate"] == 1.0  # its schedule solves the scene too
    assert result["ravens_model_ik_calls"] > 200  # one per millimetre of both descents
    assert result["ravens_model_episode_s"] == pytest.approx(
        2 * result["ravens_model_obs_s"] + result["ravens_model_motion_s"])
    assert result["speedup_vs_ravens_model"] == pytest.approx(
        result["ravens_model_episode_s"] / result["our_episode_s_same_seeds"])
    assert result["speedup_vs_ravens_model"] > 1
    # The oracle's own renders, apart: two to build the scene, one for the action.
    assert result["ravens_model_oracle_renders"] == 3 and result["ravens_model_oracle_render_s"] > 0
    assert result["ravens_model_episode_with_oracle_s"] == pytest.approx(
        result["ravens_model_episode_s"] + 3 * result["ravens_model_oracle_render_s"])
    assert result["speedup_vs_ravens_model_with_oracle"] > result["speedup_vs_ravens_model"]
    buf = io.StringIO()
    sim.print_result(result, console=Console(file=buf, width=200))
    text = buf.getvalue()
    assert "Ravens MODEL" in text and "not a measurement of Google's code" in text


def test_ravens_cameras_see_the_scene_and_the_robot():
    from etn.env import EtnEnv

    env = EtnEnv("block-insertion")
    try:
        env.reset(seed=1)
        model = sim.RavensModel(env.world)
        model.add_scenery()
        robot, block = env.world.robot.body, env.task.goals[0].objects[0]
        seen = set()
        for position, euler in sim.RAVENS_CAMERAS:
            color, depth, segm = model.render_camera(position, euler)
            assert color.shape == (480, 640, 3) and color.dtype == np.uint8 and depth.shape == (480, 640)
            assert 0.01 <= depth.min() and depth.max() <= 10.0
            seen |= set(np.unique(segm).tolist())
        assert {robot, block} <= seen  # the robot is in view, as in Ravens
        # Our own heightmap camera does not see the added scenery.
        from etn.sim import camera

        assert camera.render(env.world)["depth"].max() < 0.1
    finally:
        env.close()


def test_rope_model_uses_ravens_rope_primitive_and_physics(monkeypatch):
    """manipulating-rope: Ravens' PickPlace(height=0.02, speed=0.001), PyBullet's 50 solver
    iterations while modelled (the task's own 10 back afterwards), at most our action count."""
    from etn.env import EtnEnv

    calls = []
    real = sim.RavensModel.pick_place

    def spy(self, pick, place, height=sim.RAVENS_HEIGHT, speed=sim.RAVENS_SPEED):
        calls.append((height, speed, self.world.p.getPhysicsEngineParameters()["numSolverIterations"]))
        return real(self, pick, place, height, speed)

    monkeypatch.setattr(sim.RavensModel, "pick_place", spy)
    env = EtnEnv("manipulating-rope")
    try:
        out = sim.ravens_model_episode(env, 3, max_actions=1)
        assert out["actions"] == 1 and calls == [(0.02, 0.001, 50)]
        assert env.world.p.getPhysicsEngineParameters()["numSolverIterations"] == 10
    finally:
        env.close()


def test_model_moves_under_bullets_default_contact_threshold(monkeypatch):
    """The modelled motion runs with Bullet's 2 cm contact-breaking threshold (Ravens keeps
    it); ours (process-wide) is back once the modelled episode is over."""
    from etn.env import EtnEnv
    from etn.sim.world import CONTACT_THRESHOLD

    env = EtnEnv("block-insertion")
    current, during = [None], []
    original = env.world.p.setPhysicsEngineParameter

    def record(**kw):
        current[0] = kw.get("contactBreakingThreshold", current[0])
        return original(**kw)

    real = sim.RavensModel.pick_place

    def spy(self, *args, **kw):
        during.append(current[0])
        return real(self, *args, **kw)

    env.world.p.setPhysicsEngineParameter = record
    monkeypatch.setattr(sim.RavensModel, "pick_place", spy)
    try:
        out = sim.ravens_model_episode(env, 1, max_actions=1)
        assert out["actions"] == 1 and during == [sim.RAVENS_CONTACT_THRESHOLD] == [0.02]
        assert current[0] == CONTACT_THRESHOLD
    finally:
        env.close()


def test_spatula_world_keeps_its_solver_iterations_after_a_modelled_episode():
    """sweeping-piles: the model runs at PyBullet's 50 iterations, then the world's own
    (the spatula's 10) are back for the scenes that follow."""
    from etn.env import EtnEnv
    from etn.sim.spatula import Spatula

    env = EtnEnv("sweeping-piles")
    try:
        assert env.world.p.getPhysicsEngineParameters()["numSolverIterations"] == Spatula.SOLVER_ITERATIONS == 10
        out = sim.ravens_model_episode(env, 1, max_actions=1)
        assert out["actions"] == 1
        assert env.world.p.getPhysicsEngineParameters()["numSolverIterations"] == 10
    finally:
        env.close()
