"""Damaged checkpoints: detected at load, never acted on; resume and `evaluate last` fall back."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from etn import geometry
from etn.checkpoint import (CheckpointError, checkpoint_name, latest_valid_checkpoint, list_checkpoints,
                            load_checkpoint, read_checkpoint, save_checkpoint)


def _obs():
    return {"color": np.zeros((320, 160, 3), np.uint8), "depth": np.zeros((320, 160), np.float32),
            "pixel_size": geometry.PIXEL_SIZE, "bounds": geometry.BOUNDS.copy()}


def _flip_tensor_bytes(path, n=64):
    data = bytearray(path.read_bytes())
    header = 8 + int.from_bytes(data[:8], "little")  # safetensors: u64 header length, JSON, tensor data
    for i in range(header + 1000, header + 1000 + n):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def test_bit_flips_in_tensor_data_fail_the_checksum(run_copy):
    path = list_checkpoints(run_copy)[-1][1]
    read_checkpoint(path)  # intact: reads
    _flip_tensor_bytes(path)
    with pytest.raises(CheckpointError, match="corrupt.*checksum"):
        read_checkpoint(path)


def test_non_finite_parameters_are_refused_at_load(run_copy, tmp_path):
    import etn

    policy = etn.load_policy(run_copy, device="cpu")
    with torch.no_grad():
        next(policy.agent.parameters()).fill_(float("nan"))
    bad = tmp_path / checkpoint_name(5)
    save_checkpoint(bad, policy.agent, None, 5, json.loads((run_copy / "config.json").read_text()))
    with pytest.raises(CheckpointError, match="non-finite"):
        load_checkpoint(bad, policy.agent)


def test_act_refuses_non_finite_logits_instead_of_returning_a_corner(run_copy):
    import etn

    policy = etn.load_policy(run_copy, device="cpu")
    policy.act(_obs())  # sane parameters: acts
    with torch.no_grad():
        for p in policy.agent.pick.parameters():
            p.fill_(float("nan"))
    with pytest.raises(RuntimeError, match="pick network produced .* non-finite"):
        policy.act(_obs())


def test_finite_logits_check_is_exact_for_nan_inf_and_sums_that_overflow():
    from etn.agents.agent import finite_logits

    big = torch.full((36, 8, 8), 3e38)  # every logit finite, their sum overflows to inf
    assert finite_logits(big, "place") is big
    for bad in (float("nan"), float("inf"), -float("inf")):
        x = torch.zeros(36, 8, 8)
        x[5, 3, 2] = bad
        with pytest.raises(RuntimeError, match="place network produced 1 non-finite"):
            finite_logits(x, "place")


def test_resume_falls_back_to_the_newest_valid_checkpoint(run_copy, demos_dir, capsys):
    from etn.config import TrainConfig
    from etn.train import train

    newest = list_checkpoints(run_copy)[-1][1]
    _truncate(newest)
    step, path, skipped = latest_valid_checkpoint(run_copy)
    assert step == 1 and [p for p, _ in skipped] == [newest]
    config = TrainConfig.load(run_copy / "config.json")
    config.out, config.steps = str(run_copy), 3
    summary = train(config, progress=False)
    assert summary["resumed_from"] == 1
    err = capsys.readouterr().err
    assert f"skipped checkpoint {newest.name}" in err and "resuming from ckpt-0000001" in err
    read_checkpoint(newest)  # rewritten whole by the resumed run at step 2
    assert [s for s, _ in list_checkpoints(run_copy)] == [1, 2, 3]


def test_evaluate_last_falls_back_with_a_warning_and_a_named_broken_step_is_an_error(run_copy, capsys):
    from etn.policy import load_agent, resolve_checkpoint

    newest = list_checkpoints(run_copy)[-1][1]
    _flip_tensor_bytes(newest)
    assert resolve_checkpoint(run_copy, "last").name == checkpoint_name(1)
    assert "skipped checkpoint ckpt-0000002" in capsys.readouterr().err
    _, _, _, step = load_agent(run_copy, "last", "cpu")
    assert step == 1
    with pytest.raises(CheckpointError, match="corrupt"):
        load_agent(run_copy, "2", "cpu")


def test_no_valid_checkpoint_at_all_is_an_error(run_copy):
    for _, path in list_checkpoints(run_copy):
        _truncate(path)
    with pytest.raises(CheckpointError, match="no valid checkpoint"):
        latest_valid_checkpoint(run_copy)


def test_a_writer_killed_mid_checkpoint_leaves_only_a_temp_file_that_the_next_start_removes(run_copy, capsys):
    # A child process dies (os._exit) halfway through writing checkpoint 7.
    code = f"""
import os, sys, json
import safetensors.torch as st
from etn.policy import load_agent
from etn import checkpoint
agent = load_agent({str(run_copy)!r}, "last", "cpu")[0]
def dying_save(tensors, path, metadata=None):
    open(path, "wb").write(b"partial")
    os._exit(9)
checkpoint.save_file = dying_save
checkpoint.save_checkpoint({str(run_copy / checkpoint_name(7))!r}, agent, None, 7, {{}})
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert proc.returncode == 9, proc.stderr.decode()[-2000:]
    temps = [p for p in run_copy.iterdir() if p.name.endswith(".tmp")]
    assert len(temps) == 1 and not (run_copy / checkpoint_name(7)).exists()
    assert latest_valid_checkpoint(run_copy)[0] == 2  # the partial file is invisible to readers

    from etn.config import TrainConfig
    from etn.train import train

    config = TrainConfig.load(run_copy / "config.json")
    config.out = str(run_copy)
    train(config, progress=False)  # nothing left to train; the start still cleans the folder
    assert not temps[0].exists()
    assert "left by a killed writer" in capsys.readouterr().err


def test_old_run_with_bin_counts_in_its_config_loads_with_the_networks_bins(run_copy):
    # Runs written before the networks owned the bin counts stored them in the config too
    # (36 rotations, 18 pick angles); such a run loads, and the counts are the networks'.
    from etn.policy import load_agent

    cfg = json.loads((run_copy / "config.json").read_text())
    cfg.update(n_rotations=72, n_pick_angles=9)
    (run_copy / "config.json").write_text(json.dumps(cfg))
    step, path = list_checkpoints(run_copy)[-1]
    agent = load_agent(run_copy, "last", "cpu")[0]
    save_checkpoint(path, agent, None, step, cfg)
    _, coder, config, _ = load_agent(run_copy, "last", "cpu")
    assert coder.n_rotations == 36 and not hasattr(config, "n_rotations")


def test_training_adam_is_fused_on_cpu_and_a_resumed_run_keeps_the_live_kernel(tmp_path):
    """``make_optimizer`` takes torch's fused Adam on CPU, the same update as the multi-tensor one up
    to rounding; a checkpoint of a multi-tensor run resumes fused (and the moments carry over)."""
    from etn.train import make_optimizer

    torch.manual_seed(0)
    net = torch.nn.Linear(6, 3)
    twin = torch.nn.Linear(6, 3)
    twin.load_state_dict(net.state_dict())
    fused, plain = make_optimizer(net.parameters(), 1e-2, "cpu"), torch.optim.Adam(twin.parameters(), lr=1e-2)
    assert fused.param_groups[0]["fused"] is True
    x = torch.randn(8, 6)
    for _ in range(5):
        for model, opt in ((net, fused), (twin, plain)):
            opt.zero_grad()
            model(x).square().sum().backward()
            opt.step()
    for a, b in zip(net.parameters(), twin.parameters()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    path = save_checkpoint(tmp_path / "step_5.safetensors", twin, plain, 5, {})
    resumed = make_optimizer(net.parameters(), 1e-2, "cpu")
    load_checkpoint(path, net, resumed)
    assert resumed.param_groups[0]["fused"] is True and resumed.param_groups[0]["foreach"] is None
    state = resumed.state[next(iter(net.parameters()))]
    assert float(state["step"]) == 5 and torch.equal(state["exp_avg"], plain.state[next(iter(twin.parameters()))]["exp_avg"])
