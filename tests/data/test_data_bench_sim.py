"""The simulator benchmark's numbers and printer (on the physics-free stand-in env)."""

from __future__ import annotations

import io
import os
import sys

import pytest
from rich.console import Console

from etn.bench import sim
from etn.io import summary_line

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # for data_fake_env, any import mode
import data_fake_env  # noqa: E402


def test_bench_sim_numbers_and_table():
    result = sim.run("fake-task", 6, seed_start=1, env_factory=data_fake_env.make)
    assert result["seeds"] == [1, 3, 5, 7, 9, 11]
    # fake env: seeds 1, 7 fail with 0.5; odd seeds take 2 steps
    assert result["success_rate"] == pytest.approx(4 / 6)
    assert result["mean_reward"] == pytest.approx((4 * 1.0 + 2 * 0.5) / 6)
    assert result["mean_steps"] == pytest.approx(2.0)
    assert result["episodes_per_s"] > 0 and result["mean_episode_s"] > 0
    assert result["episodes_per_s"] == pytest.approx(1 / result["mean_episode_s"])
    buf = io.StringIO()
    sim.print_result(result, console=Console(file=buf, width=100))
    text = buf.getvalue()
    assert "episodes / s" in text and "success rate" in text and "66.7%" in text
    line = summary_line({k: v for k, v in result.items() if not isinstance(v, list)})
    assert line.startswith("task=fake-task episodes=6 seed_start=1 episodes_per_s=")
