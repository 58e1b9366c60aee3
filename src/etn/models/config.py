"""Hyper-parameters of the Equivariant Transporter models."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from etn.nn.equivariant import PADDINGS
from etn.nn.unet import HEAD_INPUTS

#: Where the place model pads the scene by the crop radius (``ModelConfig.place_border``).
PLACE_BORDERS = ("input", "features")


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of f_p, f_theta, phi and psi.

    group_order: n of C_n in the intermediate layers of f_p, phi, psi (paper: 6; 4, 8 ablated).
    n_rotations: place angles, the lift R_n of psi's output (paper/Ravens: 36, 10 degrees).
        Logit channel k = image angle +2*pi*k/n_rotations.
    n_pick_angles: gripper angle bins over [0, pi) (18, 10 degrees); f_theta is built on
        C_{2*n_pick_angles} with quotient C_{2m}/C_2 fields.
    unet_widths: regular fields per level (w0..w4) of every U-Net (channels = fields * n).
    place_channels: k, trivial output channels of phi and psi (the correlated features).
    crop_size: even diameter s of the place crop: the crop and psi's kernels are s+1 pixels
        square, centred on the pick pixel; phi's map is zero-padded by s/2 (``place_border``). Multiple of 16.
    angle_crop_size: even diameter of f_theta's crop (s+1 pixels, centred on the pick pixel).
    angle_widths: quotient fields of f_theta (lift, block 1, blocks 2-3 and convs).
    kernel_size: of all 3x3 equivariant convs; angle_lift_kernel: f_theta's first layer.
    in_channels: trivial input channels of f_p, phi, psi and f_theta: 4 (RGB-D), or 8 for the
        goal-stack agents (o_t || o_g, the goal image's RGB-D after the scene's).
    padding: what every equivariant conv sees past its input's edge
        (``etn.nn.equivariant.PADDINGS``): "replicate" (the default: the edge repeated, so the
        table continues past the image and no border shows) or "zeros" (Ravens' and the
        authors' choice; ``etn.config.TrainConfig.padding`` says which a run used).
    place_border: how phi's map gets the crop radius r of border that a valid correlation
        with psi's kernels needs (``PLACE_BORDERS``): "features" (the default: phi runs on the
        scene alone and its features are zero-padded, pad(phi(o)): the same equivariance, 40%
        fewer pixels through phi, ~10% off a lite training step, and kernels reaching past
        the workspace meet zeros instead of features of a made-up frame) or "input" (phi runs
        on the scene padded by r, phi(pad(o)), as the authors and Ravens do).
    unet_head_input: what the last conv of f_p, phi and psi reads (``etn.nn.unet.HEAD_INPUTS``):
        "leaky" (the default: the last residual block's leaky ReLU, so that a network cannot go
        constant when that block's units all switch off), "sum" (before its ReLU) or "relu"
        (every run saved before this field, ``etn.config.TrainConfig.from_dict``).
    """

    group_order: int = 6
    n_rotations: int = 36
    n_pick_angles: int = 18
    unet_widths: tuple[int, int, int, int, int] = (16, 32, 64, 112, 112)
    place_channels: int = 3
    crop_size: int = 64
    angle_crop_size: int = 64
    angle_widths: tuple[int, int, int] = (8, 16, 32)
    kernel_size: int = 3
    angle_lift_kernel: int = 5
    in_channels: int = 4
    padding: str = "replicate"
    place_border: str = "features"
    unet_head_input: str = "leaky"

    def __post_init__(self):
        if self.padding not in PADDINGS:
            raise ValueError(f"padding must be one of {', '.join(PADDINGS)}, got {self.padding!r}")
        if self.place_border not in PLACE_BORDERS:
            raise ValueError(f"place_border must be one of {', '.join(PLACE_BORDERS)}, got {self.place_border!r}")
        if self.unet_head_input not in HEAD_INPUTS:
            raise ValueError(f"unet_head_input must be one of {', '.join(HEAD_INPUTS)}, got {self.unet_head_input!r}")
        if self.crop_size % 16:
            raise ValueError(f"crop_size must be a multiple of 16 (U-Net on s+1 pixels), got {self.crop_size}")
        if self.angle_crop_size % 2:
            raise ValueError(f"angle_crop_size must be even, got {self.angle_crop_size}")
        if len(self.unet_widths) != 5 or len(self.angle_widths) != 3:
            raise ValueError("unet_widths needs 5 entries and angle_widths 3")

    @classmethod
    def lite(cls, **overrides) -> "ModelConfig":
        """Narrow preset for CPU work (about 1/10 of the default's parameters)."""
        base = dict(unet_widths=(4, 8, 16, 32, 64), angle_widths=(4, 8, 8))
        base.update(overrides)
        return cls(**base)

    def replace(self, **changes) -> "ModelConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        d = dict(d)
        for key in ("unet_widths", "angle_widths"):
            if key in d:
                d[key] = tuple(d[key])
        return cls(**d)
