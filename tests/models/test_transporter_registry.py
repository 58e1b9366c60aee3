"""The model registry: every agent builds, with the documented roles and conventions."""

import pytest
import torch

from etn.agents.registry import AGENTS, agent_names, build_networks
from etn.models.registry import build_models, model_config
from etn.models.transporter import TransporterGoalSplitPlace, TransporterPickRotated, TransporterPlace


@pytest.fixture(autouse=True, scope="module")
def _one_thread(one_thread):
    yield


def test_every_agent_builds_with_its_roles():
    for name in agent_names():
        spec = AGENTS[name]
        if spec.kind != "pick-place":  # the other baselines (tests/train/test_baselines.py)
            with pytest.raises(ValueError, match="not a pick/place network combination"):
                build_networks(name, "lite")
            continue
        models = build_networks(name, "lite")
        assert set(models) == ({"pick", "place", "pick_angle"} if spec.gripper and spec.pick == "equivariant"
                               else {"pick", "place"}), name
        is_transporter_place = isinstance(models["place"], (TransporterPlace, TransporterGoalSplitPlace))
        assert is_transporter_place == (spec.place == "transporter")
        assert models["place"].n_rotations == 36
    assert isinstance(build_networks("transporter-gripper", "lite")["pick"], TransporterPickRotated)
    assert model_config("lite", 4).group_order == 4


def test_place_models_share_the_crop_convention():
    # Either place model can follow either pick model: same outputs for the same inputs.
    torch.manual_seed(0)
    obs = torch.randn(1, 4, 64, 32)
    uv = torch.tensor([[3, 30]])
    with torch.no_grad():
        for name in ("equivariant", "transporter"):
            assert build_networks(name, "lite")["place"](obs, uv).shape == (1, 36, 64, 32)


def test_unknown_agent_and_size():
    with pytest.raises(ValueError, match="unknown agent 'nope'"):
        build_networks("nope")
    with pytest.raises(ValueError, match="pick model must be one of equivariant, transporter"):
        build_models("fcn", "equivariant")
    with pytest.raises(ValueError):
        model_config("huge")
