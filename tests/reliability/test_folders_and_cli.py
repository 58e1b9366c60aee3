"""One writer per folder, nothing written by a refused command, one `error:` line per bad path."""

import json
import os
import subprocess
import sys

import pytest

from etn.config import TrainConfig
from etn.io import FolderLocked, folder_lock
from etn.train import train


def _config(data, out, **kw):
    return TrainConfig(**{"task": "block-insertion", "data": str(data), "out": str(out), "steps": 1, **kw})


def test_a_second_writer_is_refused_naming_the_holder(demos_dir, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    with folder_lock(out, "`etn train`"):  # this process plays the first writer
        with pytest.raises(FolderLocked, match=rf"another `etn train` \(pid {os.getpid()}\)"):
            train(_config(demos_dir, out), progress=False)
    assert not any(p.name.startswith("ckpt-") for p in out.iterdir())


def test_a_stale_lock_of_a_dead_process_is_taken_over(demos_dir, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (out / ".lock").write_text(dead.stdout.strip())  # left behind by a killed `etn train`
    assert train(_config(demos_dir, out), progress=False)["steps"] == 1


def test_two_real_processes_cannot_both_write(demos_dir, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from etn.io import folder_lock\n"
         f"with folder_lock({str(out)!r}, '`etn train`'):\n print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(FolderLocked, match=f"pid {holder.pid}"):
            train(_config(demos_dir, out), progress=False)
    finally:
        holder.kill()
        holder.wait()


def test_a_benchmark_waits_for_another_filling_its_demonstrations_instead_of_failing(demos_dir, tmp_path, capsys):
    import shutil
    import time

    from etn.bench.learn import ensure_demos

    root = tmp_path / "data"
    shutil.copytree(demos_dir, root / "block-insertion-train")
    out = root / "block-insertion-train"
    holder = subprocess.Popen(  # a second `etn bench learn` cell, filling the task's demonstrations
        [sys.executable, "-c", "import sys, time; from etn.io import folder_lock\n"
         f"with folder_lock({str(out)!r}, '`etn demos`'):\n print('held', flush=True); time.sleep(2)"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        start = time.monotonic()
        assert ensure_demos("block-insertion", 1, root, progress=False) == out
        assert time.monotonic() - start > 1.0  # it waited for the holder's 2 s rather than raced it
    finally:
        holder.kill()
        holder.wait()
    assert f"waiting for another `etn demos` (pid {holder.pid})" in capsys.readouterr().err
    assert len(list(out.glob("*.npz"))) == len(list(demos_dir.glob("*.npz")))


@pytest.mark.parametrize("bad, fix", [
    ({"agent": "no-such-agent"}, "unknown agent"),
    ({"task": "no-such-task"}, "unknown task"),
    ({"device": "tpu"}, "device must be"),
    ({"demos": 5}, "holds 1 episodes"),
])
def test_a_refused_run_writes_nothing_and_the_corrected_command_then_runs(demos_dir, tmp_path, bad, fix):
    out = tmp_path / "run"
    with pytest.raises(ValueError, match=fix):
        train(_config(demos_dir, out, **bad), progress=False)
    assert not out.exists()
    assert train(_config(demos_dir, out), progress=False)["steps"] == 1


def test_a_refused_demos_command_writes_no_ledger(tmp_path):
    from etn.demos import generate

    out = tmp_path / "demos"
    with pytest.raises(ValueError, match="unknown task"):
        generate("no-such-task", "train", 1, out, progress=False)
    assert not out.exists()


def test_a_resumed_run_logs_each_step_once(demos_dir, tmp_path):
    out = tmp_path / "run"
    train(_config(demos_dir, out, steps=2, save_every=2), progress=False)
    config = TrainConfig.load(out / "config.json")
    config.steps = 4
    train(config, progress=False)
    steps = [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(steps) == len(set(steps)) and max(steps) == 4


def _etn(*args, cwd=None):
    """Run the installed console entry point as a user would."""
    return subprocess.run([sys.executable, "-c", "from etn.cli import main; main()", *args],
                          capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("case", ["missing-data", "out-is-a-file", "read-only-out", "missing-run"])
def test_bad_paths_get_one_error_line_and_no_traceback(demos_dir, tmp_path, case):
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    args = {
        "missing-data": ["train", "block-insertion", "--data", str(tmp_path / "nope"), "--out", str(tmp_path / "r")],
        "out-is-a-file": ["train", "block-insertion", "--data", str(demos_dir), "--out", str(a_file)],
        # /sys refuses new folders even to root (a chmod'ed folder would not stop root)
        "read-only-out": ["train", "block-insertion", "--data", str(demos_dir), "--out", "/sys/etn-run",
                          "--steps", "1"],
        "missing-run": ["evaluate", str(tmp_path / "no-run")],
    }[case]
    proc = _etn(*args)
    err_lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(err_lines) == 1 and err_lines[0].startswith("error: "), proc.stderr
    assert not (tmp_path / "r").exists()


def test_the_command_sets_openmp_waits_only_where_no_governor_can_step_aside():
    # Spinning OpenMP threads are the fastest alone and the slowest beside another job: where
    # /proc shows the machine's load, the thread governor (etn.threads) steps aside and OpenMP's
    # default short spin stays; elsewhere idle threads sleep. A user's own setting always wins.
    probe = ("import os, sys; import etn.threads; from etn.cli import app, main; {patch}"
             "app.command('probe')(lambda: print(os.environ.get('OMP_WAIT_POLICY'))); main(['probe'])")
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", probe.format(patch="")], capture_output=True, text=True, env=env)
    assert out.stdout.strip() == "None", out.stderr
    no_proc = "etn.threads.passive_waits_needed = lambda: True; "
    out = subprocess.run([sys.executable, "-c", probe.format(patch=no_proc)], capture_output=True, text=True, env=env)
    assert out.stdout.strip() == "PASSIVE", out.stderr
    out = subprocess.run([sys.executable, "-c", probe.format(patch=no_proc)], capture_output=True, text=True,
                         env={**env, "OMP_WAIT_POLICY": "ACTIVE"})
    assert out.stdout.strip() == "ACTIVE", out.stderr
