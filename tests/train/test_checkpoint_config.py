"""Checkpoints restore parameters, optimiser and RNG state exactly; configs round-trip."""

import numpy as np
import pytest
import torch

from etn.checkpoint import CheckpointError, list_checkpoints, load_checkpoint, save_checkpoint
from etn.config import TrainConfig


def _model_and_opt(seed=0):
    torch.manual_seed(seed)
    model = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.ReLU(), torch.nn.Linear(8, 2))
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    return model, opt


def _train_steps(model, opt, n, rng):
    for _ in range(n):
        x = torch.from_numpy(rng.normal(size=(3, 4)).astype(np.float32)) + torch.randn(3, 4)
        loss = model(x).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()


def test_resume_from_checkpoint_matches_uninterrupted_run(tmp_path):
    # uninterrupted: 6 steps
    m1, o1 = _model_and_opt()
    rng1 = np.random.default_rng(1)
    _train_steps(m1, o1, 6, rng1)
    # interrupted after 3, restored into fresh objects, 3 more
    m2, o2 = _model_and_opt()
    rng2 = np.random.default_rng(1)
    _train_steps(m2, o2, 3, rng2)
    save_checkpoint(tmp_path / "ckpt-0000003.safetensors", m2, o2, 3, {"a": 1}, rng2)
    m3, o3 = _model_and_opt(seed=123)
    rng3 = np.random.default_rng(999)
    meta = load_checkpoint(tmp_path / "ckpt-0000003.safetensors", m3, o3, rng3)
    assert meta["step"] == 3 and meta["config"] == {"a": 1}
    _train_steps(m3, o3, 3, rng3)
    for a, b in zip(m1.parameters(), m3.parameters()):
        assert torch.equal(a, b)
    assert [s for s, _ in list_checkpoints(tmp_path)] == [3]


def test_corrupt_checkpoint_names_the_file(tmp_path):
    bad = tmp_path / "ckpt-0000001.safetensors"
    bad.write_bytes(b"not a checkpoint at all")
    m, o = _model_and_opt()
    with pytest.raises(CheckpointError, match="ckpt-0000001"):
        load_checkpoint(bad, m, o)


def test_checkpoint_of_other_model_is_a_clear_error(tmp_path):
    m, o = _model_and_opt()
    save_checkpoint(tmp_path / "ckpt-0000001.safetensors", m, o, 1, {})
    other = torch.nn.Linear(3, 3)
    with pytest.raises(CheckpointError, match="does not match"):
        load_checkpoint(tmp_path / "ckpt-0000001.safetensors", other)


def test_config_round_trip_and_differences(tmp_path):
    c = TrainConfig(task="block-insertion", data="d", out="o", demos=10, steps=50, batch_size=4)
    c.save(tmp_path / "config.json")
    d = TrainConfig.load(tmp_path / "config.json")
    assert d == c
    d.steps = 100  # more steps may be asked for when resuming
    assert c.differences(d) == []
    d.demos = 1
    assert c.differences(d) == ["demos"]
    with pytest.raises(ValueError, match="unknown config fields: bogus"):
        TrainConfig.from_dict({**c.to_dict(), "bogus": 1})


def test_padding_is_saved_with_the_run_and_older_runs_load_as_zero_padded():
    from etn.agents.registry import build_agent
    from etn.nn.equivariant import EquivariantConv

    def paddings(config):
        agent, _ = build_agent(config)
        return {m.padding for m in agent.modules() if isinstance(m, EquivariantConv)}

    from etn.models.config import ModelConfig

    c = TrainConfig(task="block-insertion", data="d", out="o")
    assert c.padding == ModelConfig().padding == "replicate" and paddings(c) == {"replicate"}
    older = {k: v for k, v in c.to_dict().items() if k != "padding"}  # a run saved before the field
    assert TrainConfig.from_dict(older).padding == "zeros"
    assert paddings(TrainConfig.from_dict(older)) == {"zeros"}
    assert TrainConfig.from_dict(c.to_dict()).differences(TrainConfig.from_dict(older)) == ["padding"]
    with pytest.raises(ValueError, match="padding must be one of zeros, replicate, got 'reflect'"):
        TrainConfig(task="block-insertion", data="d", out="o", padding="reflect")


def test_place_border_is_saved_with_the_run_and_reaches_the_equivariant_place():
    from etn.agents.registry import build_agent
    from etn.models.config import ModelConfig
    from etn.models.place import EquivariantPlace

    def borders(config):
        agent, _ = build_agent(config)
        return {m.config.place_border for m in agent.modules() if isinstance(m, EquivariantPlace)}

    c = TrainConfig(task="block-insertion", data="d", out="o")
    assert c.place_border == ModelConfig().place_border == "features" and borders(c) == {"features"}
    published = TrainConfig.from_dict({**c.to_dict(), "place_border": "input"})
    assert borders(published) == {"input"} and c.differences(published) == ["place_border"]
    older = {k: v for k, v in c.to_dict().items() if k != "place_border"}  # a run saved before the field
    assert TrainConfig.from_dict(older).place_border == "input" and borders(TrainConfig.from_dict(older)) == {"input"}
    with pytest.raises(ValueError, match="place_border must be one of input, features, got 'edge'"):
        TrainConfig(task="block-insertion", data="d", out="o", place_border="edge")


def test_unet_head_input_is_saved_with_the_run_and_older_runs_keep_the_relu_head():
    from etn.agents.registry import build_agent
    from etn.nn.unet import EquivariantUNet

    def heads(config):
        agent, _ = build_agent(config)
        return {m.head_input for m in agent.modules() if isinstance(m, EquivariantUNet)}

    c = TrainConfig(task="block-insertion", data="d", out="o")
    assert c.unet_head_input == "leaky" and heads(c) == {"leaky"}
    older = {k: v for k, v in c.to_dict().items() if k != "unet_head_input"}  # a run saved before the field
    assert heads(TrainConfig.from_dict(older)) == {"relu"}
    assert c.differences(TrainConfig.from_dict(older)) == ["unet_head_input"]
    with pytest.raises(ValueError, match="unet_head_input must be one of leaky, relu, sum, got 'tanh'"):
        TrainConfig(task="block-insertion", data="d", out="o", unet_head_input="tanh")


def test_a_run_without_a_rate_trains_at_its_agents_and_saves_it():
    from etn.agents.registry import AGENTS
    from etn.config import DEFAULT_LR

    split = TrainConfig(task="goal-four-blocks", data="d", out="o", agent="transporter-goal-split")
    assert split.lr == AGENTS["transporter-goal-split"].lr == 3e-4
    assert TrainConfig.from_dict(split.to_dict()).lr == 3e-4  # the saved run states its rate
    assert TrainConfig(task="block-insertion", data="d", out="o").lr == DEFAULT_LR == AGENTS["equivariant"].lr
    assert TrainConfig(task="goal-four-blocks", data="d", out="o", agent="transporter-goal-split", lr=1e-4).lr == 1e-4
    with pytest.raises(ValueError, match="unknown agent 'transporter-goal'"):
        TrainConfig(task="goal-four-blocks", data="d", out="o", agent="transporter-goal")
    with pytest.raises(ValueError, match="lr must be a positive learning rate, got 0"):
        TrainConfig(task="block-insertion", data="d", out="o", lr=0)


def test_cosine_schedule_decays_from_lr_to_its_floor_and_fixes_the_run_length():
    from etn.config import COSINE_FLOOR

    c = TrainConfig(task="block-insertion", data="d", out="o", steps=101, lr=1e-3, lr_schedule="cosine")
    rates = [c.lr_at(step) for step in range(1, 102)]
    assert rates[0] == pytest.approx(1e-3)
    assert rates[50] == pytest.approx(1e-3 * (1 + COSINE_FLOOR) / 2)
    assert rates[-1] == pytest.approx(1e-3 * COSINE_FLOOR)
    assert all(a > b for a, b in zip(rates, rates[1:]))
    constant = TrainConfig(task="block-insertion", data="d", out="o", steps=101, lr=1e-3)
    assert {constant.lr_at(step) for step in (1, 50, 101)} == {1e-3}
    longer = TrainConfig(**{**c.to_dict(), "steps": 200})
    assert c.differences(longer) == ["steps"]  # the schedule is stretched over the run's length
    with pytest.raises(ValueError, match="lr_schedule must be one of constant, cosine"):
        TrainConfig(task="block-insertion", data="d", out="o", lr_schedule="linear")
