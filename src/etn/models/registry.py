"""Named pick/place model combinations: the paper's agents, ablations and gripper variants.

``build_models(name, size)`` returns a dict of modules with fixed roles:

* ``"pick"``: (B, 4, H, W) -> logits (B, H, W) (suction, or the pick position of the
  equivariant gripper agent), or (B, n_pick_angles, H, W) for ``TransporterPickRotated``
  (grasp angle channel j = image angle j * pi / n_pick_angles);
* ``"pick_angle"`` (equivariant gripper agent only): obs, pick_uv (B, 2) -> (B, n_pick_angles);
* ``"place"``: obs, pick_uv (B, 2) -> logits (B, n_rotations, H, W), channel k = object
  turned by image angle +2 pi k / n_rotations (both place models share the crop
  convention, so any pick can be paired with any place).

Sizes: "lite" (CPU) and "default". The equivariant parts use ``ModelConfig.lite()`` or
``ModelConfig()`` with the spec's group order; the Transporter parts use
``etn.nn.resnet.WIDTHS[size]`` and the ModelConfig's crop size, rotations and channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch.nn as nn

from etn.models.config import ModelConfig
from etn.models.pick import EquivariantPick
from etn.models.pick_angle import EquivariantPickAngle
from etn.models.place import EquivariantPlace
from etn.models.transporter import TransporterPick, TransporterPickRotated, TransporterPlace

SIZES = ("lite", "default")


@dataclass(frozen=True)
class AgentSpec:
    """Which pick and place models an agent uses.

    pick, place: "equivariant" or "transporter". gripper: parallel-jaw (pick angle) or
    suction. group_order: C_n of the equivariant parts' hidden layers (paper: 6).
    """

    name: str
    pick: str
    place: str
    gripper: bool = False
    group_order: int = 6
    description: str = ""


AGENTS: dict[str, AgentSpec] = {
    s.name: s
    for s in (
        AgentSpec("equivariant", "equivariant", "equivariant", description="Equivariant Transporter (C6)"),
        AgentSpec("transporter", "transporter", "transporter", description="Transporter Net baseline"),
        AgentSpec("equivariant-pick", "equivariant", "transporter", description="ablation: equivariant pick only"),
        AgentSpec("equivariant-place", "transporter", "equivariant", description="ablation: equivariant place only"),
        AgentSpec("equivariant-c4", "equivariant", "equivariant", group_order=4, description="group ablation C4"),
        AgentSpec("equivariant-c8", "equivariant", "equivariant", group_order=8, description="group ablation C8"),
        AgentSpec(
            "equivariant-gripper",
            "equivariant",
            "equivariant",
            gripper=True,
            description="parallel jaw: f_p + f_theta (C36/C2) + place",
        ),
        AgentSpec(
            "transporter-gripper",
            "transporter",
            "transporter",
            gripper=True,
            description="parallel jaw: pick on 18 rotated inputs + place",
        ),
    )
}


def agent_names() -> list[str]:
    return list(AGENTS)


def model_config(size: str, group_order: int = 6, **overrides) -> ModelConfig:
    """The equivariant models' config for a size name."""
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; expected one of {SIZES}")
    overrides = {"group_order": group_order, **overrides}
    return ModelConfig.lite(**overrides) if size == "lite" else ModelConfig(**overrides)


def build_models(name: str, size: str = "default", config: ModelConfig | None = None) -> dict[str, nn.Module]:
    """Modules of agent ``name`` at ``size`` (see the module docstring for their roles).

    ``config`` overrides the equivariant parts' config (its crop size, rotations and
    pick angles are used by the Transporter parts too).
    """
    try:
        spec = AGENTS[name]
    except KeyError:
        raise ValueError(f"unknown agent {name!r}; expected one of {agent_names()}") from None
    cfg = config or model_config(size, spec.group_order)
    models: dict[str, nn.Module] = {}
    if spec.pick == "equivariant":
        models["pick"] = EquivariantPick(cfg)
        if spec.gripper:
            models["pick_angle"] = EquivariantPickAngle(cfg)
    elif spec.gripper:
        models["pick"] = TransporterPickRotated(size, n_angles=cfg.n_pick_angles)
    else:
        models["pick"] = TransporterPick(size)
    if spec.place == "equivariant":
        models["place"] = EquivariantPlace(cfg)
    else:
        models["place"] = TransporterPlace(
            size, n_rotations=cfg.n_rotations, crop_size=cfg.crop_size, feature_dim=cfg.place_channels
        )
    return models
