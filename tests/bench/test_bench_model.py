"""The model benchmark's plumbing: rows, ratios, memory, the isolated worker and the table."""

import math

import pytest
import torch
from rich.console import Console

import etn.models.registry as registry
from etn.bench import model as bench
from etn.models.config import ModelConfig
from etn.models.place import EquivariantPlace
from etn.models.transporter import TransporterPick, TransporterPickRotated, TransporterPlace


def _tiny_models(name, size="lite", config=None):
    # Same roles and conventions as the real agents, a fraction of the cost.
    torch.manual_seed(0)
    spec = registry.AGENTS[name]
    pick = TransporterPickRotated((4, 8), n_angles=18) if spec.gripper else TransporterPick((4, 8))
    if spec.place == "equivariant":
        place = EquivariantPlace(ModelConfig(group_order=4, unet_widths=(1, 1, 1, 1, 1), crop_size=16))
    else:
        place = TransporterPlace((4, 8), crop_size=16)
    return {"pick": pick, "place": place}


def test_run_rows_ratios_and_initial_losses(monkeypatch):
    monkeypatch.setattr(registry, "build_models", _tiny_models)
    rows = bench.run(
        sizes=("lite",), agents=("transporter", "equivariant-place"), device="cpu",
        repeats=1, warmup=0, batches=(1, 2), isolate=False, shape=(32, 32),
    )
    assert [(r["agent"], r["batch"]) for r in rows] == [
        ("transporter", 1), ("transporter", 2), ("equivariant-place", 1), ("equivariant-place", 2)
    ]
    hw = 32 * 32
    for r in rows:
        assert r["params"] > 0 and r["step_s"] > 0 and r["step_cpu_s"] >= 0 and r["train_mb"] >= 0
        assert r["repeats"] == 1 and r["shape"] == [32, 32]
        # pick over H*W plus place over 36*H*W, both near-uniform at initialisation
        assert abs(r["first_loss"] - math.log(hw) - math.log(36 * hw)) < 1.0
        assert ("act_s" in r) == (r["batch"] == 1)
    by = {(r["agent"], r["batch"]): r for r in rows}
    assert by["transporter", 2]["vs_transporter"] == 1.0
    assert by["equivariant-place", 2]["vs_transporter"] == pytest.approx(
        by["equivariant-place", 2]["step_s"] / by["transporter", 2]["step_s"]
    )


def test_gripper_loss_and_act_use_all_angle_channels():
    models = _tiny_models("transporter-gripper")
    obs = torch.randn(2, 4, 32, 32)
    labels = (torch.tensor([[1, 2], [30, 31]]), torch.tensor([0, 17]), torch.tensor([[5, 5], [9, 9]]),
              torch.tensor([3, 35]))
    # one softmax over 18*H*W pick cells plus one over 36*H*W place cells, near-uniform at init
    loss = bench._losses(models, obs, labels)
    assert abs(loss.item() - math.log(18 * 32 * 32) - math.log(36 * 32 * 32)) < 1.0
    uv, pick_bin, place_uv, place_bin = bench._act(models, obs[:1])
    assert 0 <= pick_bin < 18 and 0 <= place_bin < 36 and uv.shape == (1, 2)
    assert bench._baseline("equivariant-gripper") == "transporter-gripper"


def test_isolated_worker_measures_a_real_agent():
    rows = bench.run(
        sizes=("lite",), agents=("equivariant",), device="cpu", repeats=1, warmup=0, batches=(1,), shape=(32, 32)
    )
    (r,) = rows
    assert "error" not in r, r
    assert r["params"] == sum(
        p.numel() for m in registry.build_models("equivariant", "lite").values() for p in m.parameters()
    )
    assert r["train_mb"] > 0 and r["act_mb"] >= 0 and r["memory_exact"]


def test_errors_are_rows_and_the_table_renders(monkeypatch):
    def broken(name, size="lite", config=None):
        raise RuntimeError("out of memory (simulated)")

    monkeypatch.setattr(registry, "build_models", broken)
    with pytest.raises(RuntimeError):
        bench.measure("transporter", "lite", 1)
    ok = {"agent": "transporter", "size": "lite", "batch": 1, "device": "cpu", "params": 10, "step_s": 1.0,
          "step_cpu_s": 2.0, "repeats": 3, "train_mb": 5.0, "first_loss": 25.0, "vs_transporter": 1.0,
          "act_s": 0.5, "act_mb": 1.0, "memory_exact": True, "shape": [320, 160]}
    err = {"agent": "equivariant", "size": "lite", "batch": 8, "device": "cpu", "error": "boom"}
    console = Console(width=200, record=True)
    console.print(bench.table([ok, err]))
    text = console.export_text()
    assert "transporter" in text and "error: boom" in text and "1.00x" in text


def test_unknown_names_are_rejected():
    with pytest.raises(ValueError):
        bench.run(agents=("nope",), isolate=False)
    with pytest.raises(ValueError):
        bench.run(sizes=("huge",), isolate=False)
