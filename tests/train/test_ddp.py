"""Data-parallel training (torchrun, gloo on the CPU): 2 processes x batch 1 train as 1 process x batch 2.

The batch of a step is drawn for the whole group from one generator state and split among
the ranks (``DemoDataset.batch(part=)``), and DDP averages the gradients, so the two runs see
the same samples and take the same steps, up to float rounding.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from etn.checkpoint import list_checkpoints, read_checkpoint
from etn.config import TrainConfig
from etn.data.dataset import DemoDataset
from etn.train import train


def test_the_parts_of_a_batch_are_the_slices_of_the_whole_batch(bi_demos):
    data = DemoDataset(bi_demos, 1)
    whole_rng, rngs = np.random.default_rng(7), [np.random.default_rng(7) for _ in range(2)]
    whole = data.batch(4, whole_rng)
    parts = [data.batch(4, rng, part=(r, 2)) for r, rng in enumerate(rngs)]
    for key in whole:
        assert torch.equal(torch.cat([p[key] for p in parts]), whole[key]), key
    # every rank's generator ends where the whole draw's does: the next batches agree too
    assert rngs[0].bit_generator.state == rngs[1].bit_generator.state == whole_rng.bit_generator.state
    assert not torch.equal(parts[0]["color"], parts[1]["color"])  # each rank its own augmented samples
    with pytest.raises(ValueError, match="does not split into 3 equal parts"):
        data.batch(4, np.random.default_rng(0), part=(0, 3))


def _ddp_cmd(data, out, steps):
    return [sys.executable, "-m", "etn.cli", "train", "block-insertion", "--data", str(data), "--out", str(out),
            "--steps", str(steps), "--batch-size", "2", "--save-every", "1", "--seed", "5", "--threads", "1",
            "--device", "cpu", "--ddp", "2"]


def _ranks_of(pid: int) -> dict[int, int]:
    """{rank: pid} of the etn.train_ddp processes below process ``pid``."""
    found, todo = {}, [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            children = (task / "children").read_text().split() if (task / "children").exists() else []
            todo += [int(c) for c in children]
        try:
            cmdline = Path(f"/proc/{p}/cmdline").read_bytes().split(b"\0")
            environ = dict(e.split(b"=", 1) for e in Path(f"/proc/{p}/environ").read_bytes().split(b"\0") if b"=" in e)
        except OSError:
            continue
        if b"etn.train_ddp" in cmdline and b"RANK" in environ:
            found[int(environ[b"RANK"])] = p
    return found


def _flat(tensors, prefix, suffix=""):
    keys = sorted(k for k in tensors if k.startswith(prefix) and k.endswith(suffix))
    return torch.cat([tensors[k].double().flatten() for k in keys])


def _rel(a, b):
    return float((a - b).norm() / b.norm())


@pytest.mark.usefixtures("one_thread")
def test_two_ranks_killed_and_resumed_match_one_process_at_batch_two(bi_demos, tmp_path):
    steps = 2
    single, ddp = tmp_path / "single", tmp_path / "ddp"
    train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(single), steps=steps, batch_size=2,
                      save_every=1, seed=5, device="cpu"), progress=False)

    # a rank killed after the first checkpoint: a clear failure of the whole command
    proc = subprocess.Popen(_ddp_cmd(bi_demos, ddp, steps), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 240
    while time.time() < deadline and not list_checkpoints(ddp) and proc.poll() is None:
        time.sleep(0.05)
    ranks = _ranks_of(proc.pid)
    assert sorted(ranks) == [0, 1], ranks
    os.kill(ranks[1], signal.SIGKILL)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode != 0, out
    assert "error: data-parallel training failed" in err, err[-2000:]
    done = [s for s, _ in list_checkpoints(ddp)]
    assert done and max(done) < steps, f"the run was not cut short: {done}"

    # the same command resumes, in two processes again, and ends where one process at batch 2 did
    result = subprocess.run(_ddp_cmd(bi_demos, ddp, steps), capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    summary = result.stdout.strip().splitlines()[-1]
    assert f"resumed_from={max(done)}" in summary and "processes=2" in summary, summary
    assert result.stdout.count("command=train") == 1  # rank 0's summary only

    a, _ = read_checkpoint(ddp / f"ckpt-{steps:07d}.safetensors")
    b, _ = read_checkpoint(single / f"ckpt-{steps:07d}.safetensors")
    first, _ = read_checkpoint(single / "ckpt-0000001.safetensors")
    moved = _rel(_flat(b, "model/"), _flat(first, "model/"))
    assert moved > 1e-3  # the parameters did move in the last step ...
    # ... and the same way in both runs. Not bit-equal: the two runs sum float32 terms (e.g. over
    # the 36 x 320 x 160 place logits) in a different order, and Adam's first steps move every
    # parameter by about +-lr whatever its gradient's size, so rounding in a near-zero gradient
    # moves a parameter by a whole step (measured, replicate padding: 4% of the last step; the
    # networks alone are batch-independent to 5e-7). Summed instead of averaged gradients, or
    # ranks drawing other samples, differ by ~100%.
    assert _rel(_flat(a, "model/"), _flat(b, "model/")) < 0.1 * moved
    # Adam's moments hold the gradients: averaged over the ranks = the batch-2 gradient (measured 2e-3)
    assert _rel(_flat(a, "optim/", "/exp_avg"), _flat(b, "optim/", "/exp_avg")) < 1e-2
    losses = [[json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()] for run in (ddp, single)]
    assert [r["step"] for r in losses[0]] == [r["step"] for r in losses[1]] == [1, 2]
    for ra, rb in zip(*losses):
        assert ra["loss"] == pytest.approx(rb["loss"], rel=1e-4)


def test_ddp_refuses_a_batch_that_does_not_split_and_a_nested_launch(bi_demos, tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from etn import distributed
    from etn.cli import app

    out = tmp_path / "r"
    monkeypatch.setattr(distributed, "start", lambda device: (distributed.Ranks(0, 2), device))  # 2 ranks
    with pytest.raises(ValueError, match="--batch-size 3 does not split into 2 processes"):
        train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), batch_size=3), progress=False)
    assert not out.exists()  # refused before anything was written
    monkeypatch.setattr(distributed, "_enabled", True)  # as under torchrun (etn.train_ddp)
    result = CliRunner().invoke(app, ["train", "block-insertion", "--data", str(bi_demos), "--out", str(out),
                                      "--ddp", "2"])
    assert result.exit_code == 2 and "leave it out under torchrun" in result.output
