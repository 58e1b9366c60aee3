"""bench learn on Ray: a real local Ray instance (2 CPUs) runs a 2x2 grid of tiny cells end to end,
one of which fails (retried once, then reported while the others finish), then resumes the half-finished grid."""

import shutil
import sys
from pathlib import Path

import pytest

from etn.bench import learn, ray_grid
from etn.cli import main
from etn.config import TrainConfig
from etn.run import config_path


@pytest.fixture(scope="module")
def local_ray():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="warning",
             object_store_memory=100 * 2**20)
    yield ray
    ray.shutdown()


def test_a_2x2_grid_with_a_failing_cell_then_its_resume(local_ray, tmp_path, capsys):
    configs = learn.grid(tasks=["block-insertion"], demos=[1, 2], agents=["equivariant", "transporter"], steps=1,
                         eval_every=1, eval_episodes=1, root=tmp_path, device="cpu")
    assert [(c.demos, c.agent) for c in configs] == [(1, "equivariant"), (1, "transporter"), (2, "equivariant"),
                                                     (2, "transporter")]
    bad = configs[3]
    # its run folder holds another run (another learning rate): the cell fails every time
    Path(bad.out).mkdir(parents=True)
    TrainConfig.from_dict({**bad.to_dict(), "lr": 0.5}).save(config_path(bad.out))

    lines = []
    cells, failures = ray_grid.run(configs, 1, tmp_path, echo=lines.append)
    assert [(c.demos, c.agent) for c in cells] == [(1, "equivariant"), (1, "transporter"), (2, "equivariant")]
    assert all(c.steps == 1 and c.best_step == 1 and 0 <= c.test_reward <= 1 for c in cells)
    (failure,) = failures
    assert (failure.agent, failure.demos, failure.attempts) == ("transporter", 2, 2)
    assert "holds a different run (differs in: lr (saved 0.5, now " in failure.error, failure.error
    assert any("transporter/2 demos failed" in line and "retrying" in line for line in lines), lines
    assert lines[0] == "grid: 0 done, 0 running, 0 failed, 4 waiting (of 4)"
    assert lines[-1] == "grid: 3 done, 0 running, 1 failed, 0 waiting (of 4)", lines
    assert "block-insertion" in capsys.readouterr().out  # the table, from the run folders

    # the half-finished grid resumes (the same grid from the command line, on this Ray instance):
    # the finished cells are skipped, the repaired one runs
    finished = {c.out: (Path(c.out) / learn.CELL_FILE).stat().st_mtime_ns for c in configs[:3]}
    shutil.rmtree(bad.out)
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "learn", "--tasks", "block-insertion", "--demos", "1,2", "--agents", "equivariant,transporter",
              "--steps", "1", "--eval-every", "1", "--eval-episodes", "1", "--test-episodes", "1",
              "--root", str(tmp_path), "--device", "cpu", "--ray", "local"])
    out = capsys.readouterr().out.splitlines()
    assert exit_.value.code == 0, out
    assert "grid: 3 of 4 cells already finished, skipped" in out
    assert "grid: 4 done, 0 running, 0 failed, 0 waiting (of 4)" in out
    assert out[-1].startswith("command=bench-learn cells=4 failed=0 "), out[-1]
    assert {out: (Path(out) / learn.CELL_FILE).stat().st_mtime_ns for out in finished} == finished
    assert (Path(bad.out) / learn.CELL_FILE).exists()


def test_without_ray_the_option_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    with pytest.raises(SystemExit) as exit_:
        main(["bench", "learn", "--ray", "local", "--root", str(tmp_path), "--steps", "1"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'pip install -e ".[ray]"' in err[0], err


def test_demos_on_ray_are_the_files_of_a_local_run(local_ray, tmp_path):
    """``etn demos --ray``: 2 Ray actors play the seeds, this process writes them in seed order; the
    episodes (images, actions, rewards, metadata) are those of a local single-process run."""
    from etn.data.episodes import EpisodeDir

    here, there = tmp_path / "local", tmp_path / "ray"
    assert main_ok(["demos", "block-insertion", "--episodes", "3", "--out", str(here)])
    line = main_ok(["demos", "block-insertion", "--episodes", "3", "--out", str(there), "--workers", "2",
                    "--ray", "local"])
    assert " new=3 " in line and " workers=2" in line
    a, b = EpisodeDir(here), EpisodeDir(there)
    assert a.seeds() == b.seeds() == [0, 2, 4]
    assert [p.name for p in a.paths()] == [p.name for p in b.paths()]
    for x, y in zip(a, b):
        for key in ("color", "depth", "pick", "place", "rewards"):
            assert (getattr(x, key) == getattr(y, key)).all(), (x.seed, key)
        assert x.meta() == y.meta()
    assert (here / "ledger.json").read_text() == (there / "ledger.json").read_text()


def main_ok(argv) -> str:
    """Run the etn command; its last stdout line (the summary), asserting exit status 0."""
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer), pytest.raises(SystemExit) as exit_:
        main(argv)
    out = buffer.getvalue().strip().splitlines()
    assert exit_.value.code == 0, out
    return out[-1]
