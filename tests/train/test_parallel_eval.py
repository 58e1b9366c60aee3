"""Parallel evaluation: N spawned workers play the same episodes as the serial run, seed for seed."""

import pytest
from typer.testing import CliRunner

from etn.cli import app
from etn.config import TrainConfig
from etn.evaluate import evaluate_agent
from etn.policy import load_agent
from etn.train import train


@pytest.fixture(scope="module")
def run_dir(bi_demos, tmp_path_factory, one_thread):
    out = tmp_path_factory.mktemp("peval") / "run"
    # 3 steps: the policy already solves most seeds, so the rewards are not all zero
    train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=3), progress=False)
    return out


def test_two_workers_play_the_serial_episodes(run_dir):
    """Same per-episode rewards and the very same frames (so the same actions) with 2 workers as with 1."""
    agent, coder, config, _ = load_agent(run_dir, device="cpu")
    serial_frames, parallel_frames = [], []
    serial = evaluate_agent(agent, coder, config.task, 3, progress=False, frames=serial_frames)
    parallel = evaluate_agent(agent, coder, config.task, 3, progress=False, frames=parallel_frames,
                              workers=2, config=config)
    assert (serial["workers"], parallel["workers"]) == (1, 2) and parallel["seconds"] > 0
    assert parallel["seeds"] == serial["seeds"] == [1, 3, 5]
    assert parallel["rewards"] == serial["rewards"], (parallel["rewards"], serial["rewards"])
    assert parallel["motion_failures"] == serial["motion_failures"]
    assert len(parallel_frames) == len(serial_frames)
    assert all((a == b).all() for a, b in zip(parallel_frames, serial_frames))
    assert sum(serial["rewards"]) > 0  # a real policy, not three failed episodes


def test_the_cli_passes_workers_and_reports_the_wall_time(run_dir, monkeypatch):
    import etn.evaluate

    calls = []

    def fake(agent, coder, task, episodes, device, **kwargs):
        calls.append(kwargs)
        return {"episodes": episodes, "mean_reward": 0.5, "solved": 0.5, "workers": kwargs["workers"],
                "seconds": 1.25}

    monkeypatch.setattr(etn.evaluate, "evaluate_agent", fake)
    result = CliRunner().invoke(app, ["evaluate", str(run_dir), "--episodes", "4", "--workers", "2",
                                      "--device", "cpu"])
    assert result.exit_code == 0, result.output
    assert calls[0]["workers"] == 2 and calls[0]["config"].task == "block-insertion"
    assert result.output.strip().splitlines()[-1].endswith("workers=2 seconds=1.25")


def test_parallel_evaluation_needs_the_config_and_a_positive_count(run_dir):
    agent, coder, config, _ = load_agent(run_dir, device="cpu")
    with pytest.raises(ValueError, match="needs the run's config"):
        evaluate_agent(agent, coder, config.task, 2, progress=False, workers=2)
    with pytest.raises(ValueError, match="workers must be >= 1"):
        evaluate_agent(agent, coder, config.task, 2, progress=False, workers=0)
