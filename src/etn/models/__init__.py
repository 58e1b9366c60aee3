"""Equivariant Transporter models: f_p (pick position), f_theta (pick angle), place (phi, psi).

All take the normalised observation from ``preprocess`` (B, 4, H, W) and return
logits; pixel indices are (row u, column v); angles are image-frame, CCW as displayed.
"""

from etn.models.config import ModelConfig
from etn.models.pick import EquivariantPick
from etn.models.pick_angle import EquivariantPickAngle
from etn.models.place import EquivariantPlace
from etn.models.preprocess import crop_around, preprocess

__all__ = [
    "ModelConfig",
    "EquivariantPick",
    "EquivariantPickAngle",
    "EquivariantPlace",
    "preprocess",
    "crop_around",
]
