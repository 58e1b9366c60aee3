"""`etn doctor`: a one-line verdict on a run or dataset folder, non-zero exit when something is wrong."""

import json
import subprocess
import sys

import pytest

from etn.checkpoint import list_checkpoints
from etn.doctor import diagnose


def _doctor(path):
    return subprocess.run([sys.executable, "-c", "from etn.cli import main; main()", "doctor", str(path)],
                          capture_output=True, text=True)


def test_a_healthy_run_and_dataset_pass(run_copy, demos_dir):
    proc = _doctor(run_copy)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("ok: run") and "2 checkpoints verified" in proc.stdout
    proc = _doctor(demos_dir)
    assert proc.returncode == 0 and proc.stdout.startswith("ok: dataset") and "1 episodes verified" in proc.stdout


def test_a_corrupt_checkpoint_fails_the_run(run_copy):
    path = list_checkpoints(run_copy)[0][1]
    data = bytearray(path.read_bytes())
    data[-100] ^= 0xFF
    path.write_bytes(bytes(data))
    proc = _doctor(run_copy)
    assert proc.returncode == 1 and proc.stdout.startswith("FAILED: run") and "corrupt" in proc.stdout
    assert len(proc.stdout.strip().splitlines()) == 1


def test_leftover_temp_files_and_a_foreign_config_are_reported(run_copy):
    (run_copy / ".ckpt-0000003.safetensors.x.tmp").write_bytes(b"partial")
    cfg = json.loads((run_copy / "config.json").read_text())
    cfg["seed"] = 7  # config.json no longer matches what the checkpoints were trained with
    (run_copy / "config.json").write_text(json.dumps(cfg))
    diag = diagnose(run_copy)
    assert not diag.ok
    assert any("temporary file" in p for p in diag.problems)
    assert any("another config" in p and "seed" in p for p in diag.problems)


def test_a_damaged_episode_fails_the_dataset(demos_dir, tmp_path):
    import shutil

    copy = tmp_path / "demos"
    shutil.copytree(demos_dir, copy)
    episode = sorted(copy.glob("*.npz"))[0]
    episode.write_bytes(episode.read_bytes()[:1000])
    diag = diagnose(copy)
    assert not diag.ok and episode.name in diag.line()


def test_nothing_there_is_a_clear_error(tmp_path):
    proc = _doctor(tmp_path / "nope")
    assert proc.returncode == 2 and proc.stderr.startswith("error: nothing at")
    with pytest.raises(ValueError, match="is a file"):
        (tmp_path / "f").write_text("x")
        diagnose(tmp_path / "f")
