"""Training end to end on a real demonstration: it learns, it resumes after a kill, it refuses mix-ups."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from etn.checkpoint import list_checkpoints, read_checkpoint
from etn.config import TrainConfig
from etn.data.episodes import EpisodeDir
from etn.train import train


def _losses(run):
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]


def test_a_few_steps_on_one_demo_learn_the_pick(bi_demos, tmp_path):
    import etn

    out = tmp_path / "run"
    config = TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=20, augment=False)
    train(config, progress=False)
    records = [r for r in _losses(out) if "loss" in r]
    assert records[-1]["loss"] < 0.8 * records[0]["loss"], records
    # the policy now picks the demonstrated object (within 5 cells = 1.6 cm of the demo's pick)
    ep = EpisodeDir(bi_demos)[0]
    policy = etn.load_policy(out, device="cpu")
    plan = policy.plan({"color": ep.color[0], "depth": ep.depth[0], "pixel_size": policy.coder.pixel_size,
                        "bounds": policy.coder.bounds})
    true_uv = policy.coder.pixel(ep.pick[0][:2])
    assert np.abs(np.subtract(plan["pick_uv"], true_uv)).max() <= 5, (plan["pick_uv"], true_uv)


def _train_cmd(data, out, steps, save_every):
    return [
        sys.executable, "-m", "etn.cli", "train", "block-insertion", "--data", str(data), "--out", str(out),
        "--steps", str(steps), "--save-every", str(save_every), "--seed", "3",
    ]


def _params(path):
    tensors, _ = read_checkpoint(path)
    return {k: v for k, v in tensors.items() if k.startswith("model/")}


def test_killed_run_resumes_and_matches_an_uninterrupted_one(bi_demos, tmp_path):
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    subprocess.run(_train_cmd(bi_demos, whole, 4, 2), check=True, capture_output=True)
    proc = subprocess.Popen(_train_cmd(bi_demos, cut, 4, 1), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and not any(s >= 2 for s, _ in list_checkpoints(cut)):
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = [s for s, _ in list_checkpoints(cut)]
    assert done and max(done) < 4, f"the run was not cut short: {done}"
    result = subprocess.run(_train_cmd(bi_demos, cut, 4, 1), check=True, capture_output=True, text=True)
    summary = result.stdout.strip().splitlines()[-1]
    assert f"resumed_from={max(done)}" in summary, summary
    a, b = _params(whole / "ckpt-0000004.safetensors"), _params(cut / "ckpt-0000004.safetensors")
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_a_run_folder_refuses_a_different_run(bi_demos, tmp_path):
    out = tmp_path / "run"
    train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=1), progress=False)
    with pytest.raises(ValueError, match="differs in: agent \\(saved 'equivariant', now 'transporter'\\)"):
        train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=1, agent="transporter"),
              progress=False)


def test_a_transporter_run_resumes_whatever_the_equivariant_settings(bi_demos, tmp_path):
    # the settings reach the equivariant networks only, so an older Transporter run (saved as
    # zero-padded) resumes under today's defaults, and keeps its saved values
    out = tmp_path / "run"
    train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=1, agent="transporter",
                      padding="zeros", place_border="input"), progress=False)
    result = train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=2,
                               agent="transporter"), progress=False)
    assert result["resumed_from"] == 1
    saved = TrainConfig.load(out / "config.json")
    assert (saved.padding, saved.place_border) == ("zeros", "input")
    # an equivariant run is another model under the other padding: refused
    equivariant = tmp_path / "eq"
    train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(equivariant), steps=1, padding="zeros"),
          progress=False)
    with pytest.raises(ValueError, match="differs in: padding \\(saved 'zeros', now 'replicate'\\)"):
        train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(equivariant), steps=1), progress=False)


def test_more_demos_than_stored_is_a_clear_error(bi_demos, tmp_path):
    with pytest.raises(ValueError, match="holds 1 episodes, but 5 were requested"):
        train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(tmp_path / "r"), demos=5),
              progress=False)


def test_stop_at_ends_the_run_at_its_first_perfect_validation_and_a_resume_keeps_it_stopped(bi_demos, tmp_path):
    from etn.run import best_step, eval_curve

    out = tmp_path / "run"
    config = TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=60, eval_every=10,
                         eval_episodes=1, stop_at=1.0, device="cpu")
    result = train(config, progress=False)
    curve = eval_curve(out)
    stopped = result["stopped_at"]
    assert stopped is not None and stopped < 60, curve  # block-insertion, 1 demo: solved within tens of steps
    assert curve[-1] == (stopped, 1.0) and all(reward < 1.0 for _, reward in curve[:-1]), curve
    assert max(s for s, _ in list_checkpoints(out)) == stopped  # its last checkpoint is the stopping step
    assert best_step(out) == stopped  # the step a whole run would have picked (ties go to the earliest)
    assert max(r["step"] for r in _losses(out)) == stopped
    again = train(config, progress=False)  # re-running the command: nothing more to train
    assert (again["resumed_from"], again["stopped_at"]) == (stopped, stopped)
    assert max(s for s, _ in list_checkpoints(out)) == stopped and eval_curve(out) == curve
    with pytest.raises(ValueError, match="stop_at"):
        TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), stop_at=1.5)


def test_a_resumed_run_counts_its_time_on_and_does_the_evaluation_its_kill_cut_short(bi_demos, tmp_path):
    from etn.run import eval_curve, train_seconds, truncate_metrics

    out = tmp_path / "run"
    first = train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=2, eval_every=2,
                              eval_episodes=1, device="cpu"), progress=False)
    assert [s for s, _ in eval_curve(out)] == [2]
    # killed during the evaluation after step 2's checkpoint: the metrics end with the step-2 losses
    records = _losses(out)
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records if "eval/mean_reward" not in r))
    before = train_seconds(out)
    assert 0 < before < first["train_seconds"]
    second = train(TrainConfig(task="block-insertion", data=str(bi_demos), out=str(out), steps=4, eval_every=2,
                               eval_episodes=1, device="cpu"), progress=False)
    assert second["resumed_from"] == 2
    assert [s for s, _ in eval_curve(out)] == [2, 4]  # step 2's evaluation was done on resuming
    times = [r["time"] for r in _losses(out)]
    assert times == sorted(times) and times[0] > 0  # counted on from the first process's, not from 0
    assert second["train_seconds"] == pytest.approx(train_seconds(out), abs=0.5) and train_seconds(out) > before
    assert second["train_seconds"] > second["seconds"]  # it includes the first process's time
    truncate_metrics(out, 2)
    assert train_seconds(out, 2) == train_seconds(out) < second["train_seconds"]
