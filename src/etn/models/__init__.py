"""Equivariant Transporter models: f_p (pick position), f_theta (pick angle), place (phi, psi).

All take the normalised observation of ``etn.models.preprocess.preprocess`` (B, 4, H, W) and return
logits; pixel indices are (row u, column v); angles are image-frame, CCW as displayed.
``etn.models.preprocess`` is the module (the observation's normalisation and crops), not
re-exported as a function, so that ``import etn.models.preprocess`` names the module.
"""

from etn.models.config import ModelConfig
from etn.models.pick import EquivariantPick
from etn.models.pick_angle import EquivariantPickAngle
from etn.models.place import EquivariantPlace
from etn.models.preprocess import crop_around

__all__ = [
    "ModelConfig",
    "EquivariantPick",
    "EquivariantPickAngle",
    "EquivariantPlace",
    "crop_around",
]
