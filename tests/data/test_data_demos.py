"""The demonstration generator: seeds, resume, workers, refusal of foreign folders.

Most tests use a physics-free stand-in env (``data_fake_env``) to check the
bookkeeping quickly; ``test_real_env_*`` run the real block-insertion oracle.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # for data_fake_env, any import mode
import data_fake_env  # noqa: E402
from etn import demos
from etn.data.episodes import DatasetError, EpisodeDir, load_episode
from etn.io import summary_line

FAKE = data_fake_env.make
FAKE_SEEDS = [0, 2, 6, 8, 12, 14]  # train seeds 4, 10 fail in the fake env


def gen(out, n, task="fake-task", split="train", workers=1, factory=FAKE):
    return demos.generate(task, split, n, out, workers=workers, progress=False, env_factory=factory)


def assert_same_episodes(a: Path, b: Path) -> None:
    da, db = EpisodeDir(a), EpisodeDir(b)
    assert da.seeds() == db.seeds()
    assert [p.name for p in da.paths()] == [p.name for p in db.paths()]
    for x, y in zip(da, db):
        for key in ("color", "depth", "pick", "place", "rewards"):
            assert np.array_equal(getattr(x, key), getattr(y, key)), (x.seed, key)


def test_single_run_seeds_and_ledger(tmp_path):
    summary = gen(tmp_path, 4)
    ds = EpisodeDir(tmp_path)
    assert ds.seeds() == FAKE_SEEDS[:4] and ds.task == "fake-task" and ds.split == "train"
    assert summary["episodes"] == 4 and summary["new"] == 4 and summary["attempted"] == 5
    assert summary["failed"] == 1 and summary["first_seed"] == 0 and summary["last_seed"] == 8
    assert "task" not in summary and "split" not in summary  # the CLI passes those itself
    line = summary_line(summary)
    assert line.startswith(f"out={tmp_path} episodes=4 new=4 attempted=5 failed=1") and "\n" not in line
    ledger = json.loads((tmp_path / "ledger.json").read_text())
    assert ledger["next_seed"] == 10 and ledger["failed_seeds"] == [4]
    ep = ds[1]
    assert ep.n_steps == 1 + 2 % 2 and ep.total_reward > 0.99 and ep.renderer == "fake"
    assert ep.meta()["max_steps"] == 3 and ep.meta()["source"] == "oracle"
    assert ep.color.shape == (ep.n_steps + 1, 320, 160, 3)
    # enough already: nothing is run
    again = gen(tmp_path, 3)
    assert again["new"] == 0 and again["attempted"] == 0 and EpisodeDir(tmp_path).seeds() == FAKE_SEEDS[:4]


def test_resume_refuses_episodes_drawn_by_another_renderer(tmp_path):
    """A folder filled before the camera or the scenes changed is not topped up with new ones."""
    gen(tmp_path, 2)

    def redrawn(task, split):
        env = FAKE(task, split)
        env.renderer = "fake-v2"
        return env

    with pytest.raises(DatasetError, match="drawn by 'fake', this etn draws 'fake-v2'"):
        gen(tmp_path, 4, factory=redrawn)
    assert EpisodeDir(tmp_path).seeds() == FAKE_SEEDS[:2]  # nothing was added
    assert gen(tmp_path, 3)["new"] == 1  # the same renderer goes on


def test_env_protocol_names_what_is_missing(tmp_path):
    assert demos.check_demo_env(FAKE("fake-task", "train")).renderer == "fake"

    class NoOracle:
        max_steps, renderer = 3, "fake"

        def reset(self, *, seed):
            return {}, {}

        def step(self, action):
            raise AssertionError("never reached")

    with pytest.raises(TypeError, match=r"NoOracle cannot make demonstrations: it lacks \['oracle_action'\]"):
        demos.run_episode(NoOracle(), 0)
    with pytest.raises(RuntimeError, match=r"seed 0 raised TypeError: .*lacks \['oracle_action'\]"):
        gen(tmp_path, 1, factory=lambda task, split: NoOracle())


def test_test_split_uses_odd_seeds(tmp_path):
    gen(tmp_path, 3, split="test")
    assert EpisodeDir(tmp_path).seeds() == [3, 5, 9]  # 1 and 7 fail (seed % 3 == 1)


def test_resume_equals_single_run(tmp_path):
    gen(tmp_path / "once", 5)
    gen(tmp_path / "resumed", 2)
    gen(tmp_path / "resumed", 3)  # stops right after seed 6 (seed 4 failed on the way)
    gen(tmp_path / "resumed", 5)
    assert EpisodeDir(tmp_path / "resumed").seeds() == FAKE_SEEDS[:5]
    assert_same_episodes(tmp_path / "once", tmp_path / "resumed")
    assert json.loads((tmp_path / "resumed" / "ledger.json").read_text())["failed_seeds"] == [4, 10]


def test_failed_seed_is_not_retried(tmp_path):
    gen(tmp_path, 2)  # seeds 0, 2; next seed 4 (fails)
    calls = []

    class Counting(data_fake_env.FakeEnv):
        def reset(self, seed=None):
            calls.append(seed)
            return super().reset(seed)

    gen(tmp_path, 3, factory=lambda task, split: Counting(task, split))
    assert calls == [4, 6]
    gen(tmp_path, 4, factory=lambda task, split: Counting(task, split))
    assert calls == [4, 6, 8]  # neither 4 nor any stored seed again


def test_workers_give_the_same_episodes(tmp_path):
    gen(tmp_path / "w1", 5, workers=1)
    summary = gen(tmp_path / "w2", 5, workers=2)
    assert summary["workers"] == 2 and summary["episodes"] == 5
    assert_same_episodes(tmp_path / "w1", tmp_path / "w2")
    assert json.loads((tmp_path / "w2" / "ledger.json").read_text())["next_seed"] == 14


def test_refuses_other_task_or_split(tmp_path):
    gen(tmp_path, 1)
    with pytest.raises(DatasetError, match="fake-task.*not 'other-task'"):
        gen(tmp_path, 2, task="other-task")
    with pytest.raises(DatasetError, match="'train'.*not 'fake-task' 'test'"):
        gen(tmp_path, 2, split="test")
    # also without a ledger (e.g. a folder copied by hand): the episodes' metadata decides
    (tmp_path / "ledger.json").unlink()
    with pytest.raises(DatasetError, match=r"000000-seed0\.npz.*task is 'fake-task'"):
        gen(tmp_path, 2, task="other-task")
    with pytest.raises(ValueError, match="split"):
        gen(tmp_path / "x", 1, split="val")


def test_refuses_foreign_files(tmp_path):
    (tmp_path / "readme.txt").write_text("not an episode")
    with pytest.raises(DatasetError, match=r"readme\.txt"):
        gen(tmp_path, 1)


def _broken_env(task, split):
    raise RuntimeError("no such scene")


class _Exploding(data_fake_env.FakeEnv):
    def step(self, action):
        if self.seed == 2:
            raise FloatingPointError("physics exploded")
        return super().step(action)


def _exploding(task, split):
    return _Exploding(task, split)


@pytest.mark.parametrize("workers", [1, 2])
def test_errors_surface_with_the_seed(tmp_path, workers):
    with pytest.raises(RuntimeError, match="seed 2 raised FloatingPointError: physics exploded"):
        gen(tmp_path / "a", 3, workers=workers, factory=_exploding)
    assert EpisodeDir(tmp_path / "a").seeds() == [0]  # what came before is kept
    with pytest.raises(RuntimeError, match="no such scene"):  # and no hang with a pool
        gen(tmp_path / "b", 1, workers=workers, factory=_broken_env)


_KILLED_GENERATOR = textwrap.dedent("""
    import sys, time
    import data_fake_env
    from etn import demos

    class Slow(data_fake_env.FakeEnv):
        def step(self, action):
            time.sleep(0.05)
            return super().step(action)

    demos.generate("fake-task", "train", 50, sys.argv[1], progress=False,
                   env_factory=lambda task, split: Slow(task, split))
""")


def test_resume_after_sigkill(tmp_path):
    out = tmp_path / "killed"
    env = dict(os.environ)
    here = str(Path(__file__).resolve().parent)
    src = str(Path(demos.__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([here, src, env.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_GENERATOR, str(out)], env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if out.is_dir() and len([p for p in out.glob("*.npz")]) >= 3:
                break
            time.sleep(0.01)
        else:
            pytest.fail("the generator wrote nothing")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    n_before = len(EpisodeDir(out))
    assert 3 <= n_before < 50
    gen(out, n_before + 3)
    gen(tmp_path / "once", n_before + 3)
    assert_same_episodes(out, tmp_path / "once")
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


# --------------------------------------------------------------------------- the real env
def _real_env_or_skip():
    try:
        from etn.env import EtnEnv  # noqa: F401
    except ImportError as err:
        pytest.skip(f"etn.env not available: {err}")


def test_real_env_resume_and_workers(tmp_path):
    """block-insertion: 2 then 4 episodes with 1 worker == 4 at once with 2 workers."""
    _real_env_or_skip()
    gen(tmp_path / "resumed", 2, task="block-insertion", factory=demos.DEFAULT_ENV_FACTORY)
    first = EpisodeDir(tmp_path / "resumed").seeds()
    assert len(first) == 2
    gen(tmp_path / "resumed", 4, task="block-insertion", factory=demos.DEFAULT_ENV_FACTORY)
    summary = gen(tmp_path / "w2", 4, task="block-insertion", workers=2, factory=demos.DEFAULT_ENV_FACTORY)
    resumed = EpisodeDir(tmp_path / "resumed", task="block-insertion", split="train")
    seeds = resumed.seeds()
    assert len(seeds) == 4 and len(set(seeds)) == 4 and seeds[:2] == first
    assert all(s % 2 == 0 for s in seeds) and seeds == sorted(seeds)
    assert summary["episodes"] == 4
    assert_same_episodes(tmp_path / "resumed", tmp_path / "w2")
    ep = resumed[0]
    assert ep.total_reward > 0.99 and ep.color.shape[1:] == (320, 160, 3) and ep.depth.dtype == np.float32
    assert load_episode(resumed.paths()[0]).task == "block-insertion"
