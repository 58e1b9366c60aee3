"""The pick and place networks of an agent: ``build_models(pick, place, gripper, size)``.

The named combinations (the paper's agents, ablations and gripper variants) are
``etn.agents.registry.AGENTS``. ``build_models`` returns a dict of modules with fixed roles:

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

import torch.nn as nn

from etn.models.config import ModelConfig
from etn.models.pick import EquivariantPick
from etn.models.pick_angle import EquivariantPickAngle
from etn.models.place import EquivariantPlace
from etn.models.transporter import TransporterGoalSplitPlace, TransporterPick, TransporterPickRotated, TransporterPlace

SIZES = ("lite", "default")
#: kinds of pick and place network
KINDS = ("equivariant", "transporter")
#: goal conditioning: None (no goal image), "stack" (o_t || o_g as the input of every network),
#: "split" (Transporter-Goal-Split: a goal network gates the place features; pick on o_t || o_g)
GOALS = (None, "stack", "split")
#: RGB-D channels of one image after ``etn.models.preprocess``
IMAGE_CHANNELS = 4


def model_config(size: str, group_order: int = 6, **overrides) -> ModelConfig:
    """The equivariant models' config for a size name."""
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; expected one of {SIZES}")
    overrides = {"group_order": group_order, **overrides}
    return ModelConfig.lite(**overrides) if size == "lite" else ModelConfig(**overrides)


def build_models(pick: str, place: str, gripper: bool = False, size: str = "default", group_order: int = 6,
                 config: ModelConfig | None = None, goal: str | None = None,
                 **model_fields: str | None) -> dict[str, nn.Module]:
    """The modules of a pick/place combination at ``size`` (roles: the module docstring).

    pick, place: "equivariant" or "transporter"; gripper: parallel-jaw (a pick angle) or
    suction; group_order: C_n of the equivariant parts' hidden layers; goal: see ``GOALS`` (the
    goal-conditioned networks take (B, 8, H, W) = o_t || o_g); model_fields: ``ModelConfig``
    fields of the equivariant parts (``padding`` of their convolutions, ``place_border`` of their
    place; None or absent: ModelConfig's default; the Transporter parts zero-pad and pad their
    input, as in Ravens). ``config`` overrides
    the equivariant parts' config (its crop size, rotations and pick angles are used by the
    Transporter parts too).
    """
    for role, kind in (("pick", pick), ("place", place)):
        if kind not in KINDS:
            raise ValueError(f"{role} model must be one of {', '.join(KINDS)}, got {kind!r}")
    if goal not in GOALS:
        raise ValueError(f"goal must be one of {GOALS}, got {goal!r}")
    if goal == "split" and (pick, place, gripper) != ("transporter", "transporter", False):
        raise ValueError("goal 'split' is the Transporter-Goal-Split baseline: transporter pick and place, suction")
    channels = 2 * IMAGE_CHANNELS if goal else IMAGE_CHANNELS
    extra = {k: v for k, v in model_fields.items() if v is not None}
    cfg = config or model_config(size, group_order, in_channels=channels, **extra)
    models: dict[str, nn.Module] = {}
    if pick == "equivariant":
        models["pick"] = EquivariantPick(cfg)
        if gripper:
            models["pick_angle"] = EquivariantPickAngle(cfg)
    elif gripper:
        models["pick"] = TransporterPickRotated(size, n_angles=cfg.n_pick_angles, in_channels=channels)
    else:
        models["pick"] = TransporterPick(size, in_channels=channels)
    if place == "equivariant":
        models["place"] = EquivariantPlace(cfg)
    elif goal == "split":
        models["place"] = TransporterGoalSplitPlace(
            size, n_rotations=cfg.n_rotations, crop_size=cfg.crop_size, feature_dim=cfg.place_channels,
            scene_channels=IMAGE_CHANNELS,
        )
    else:
        models["place"] = TransporterPlace(
            size, n_rotations=cfg.n_rotations, crop_size=cfg.crop_size, feature_dim=cfg.place_channels,
            in_channels=channels,
        )
    return models
