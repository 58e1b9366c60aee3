"""Encoding world actions as network labels and decoding network outputs as world actions.

Labels (what the networks are trained on):

* pick cell ``pick_uv`` (row, col) and, for the parallel-jaw gripper, the pick
  angle bin ``pick_bin`` in [0, n_pick_angles): image angle ``pick_bin * pi / n``
  (the gripper is bilaterally symmetric, so angles are taken modulo pi);
* place cell ``place_uv`` and place rotation bin ``place_bin`` in [0, n_rotations):
  the picked object turned by image angle ``place_bin * 2 pi / n``.

World yaws are counter-clockwise about +z; the heightmap is a mirror image of
the world (rows along +y), so an image angle is minus the world yaw
(``geometry.image_angle``). The object turns by ``place.theta - pick.theta``.

Pose vectors (the regression agents: Conv-MLP, GT-State MLP): a pose (x, y, theta) is the
4-vector ``((x - cx) / POSE_SCALE, (y - cy) / POSE_SCALE, cos theta, sin theta)``, (cx, cy)
the workspace's centre; an action is 8 numbers (``pose_targets``, ``action_from_vector``): the
pick's pose vector, then the place's with the *turn* ``place.theta - pick.theta`` as its angle.
The turn is what the object does and what the scene determines; the two yaws alone are not
(SE(2) augmentation adds its random angle to both, and a suction pick's yaw is arbitrary), so
a regressor of the place's absolute yaw learns the mean of noise. Zeng et al.'s GT-State agent
likewise leaves the action's angles out of its augmentation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from etn import geometry

#: Metres per unit of a pose vector's position (the workspace's half width in x).
POSE_SCALE = 0.25
#: Numbers of a pose vector, and of an action's (pick, then place).
POSE_DIM = 4
ACTION_DIM = 2 * POSE_DIM


@dataclass(frozen=True)
class ActionCoder:
    """Converts between world actions and (pixel, angle-bin) labels for one observation grid."""

    n_rotations: int = 36
    n_pick_angles: int = 18
    bounds: tuple = tuple(map(tuple, geometry.BOUNDS))
    pixel_size: float = geometry.PIXEL_SIZE

    @classmethod
    def for_networks(cls, models: dict) -> "ActionCoder":
        """The coder of the modules of ``etn.models.registry.build_models``: rotation bins of
        the place network, pick-angle bins of the pick-angle network or of the rotated
        Transporter pick (suction agents have none; the default is kept)."""
        n_pick_angles = getattr(models.get("pick_angle"), "m", None) or getattr(models["pick"], "n_angles", None)
        return cls(n_rotations=int(models["place"].n_rotations),
                   **({} if n_pick_angles is None else {"n_pick_angles": int(n_pick_angles)}))

    # -- world -> labels ---------------------------------------------------
    def pick_bin(self, pick_theta: float) -> int:
        """Pick-angle bin of a gripper yaw (bilateral: modulo pi)."""
        return geometry.angle_to_bin(geometry.image_angle(pick_theta), self.n_pick_angles, period=math.pi)

    def place_bin(self, pick_theta: float, place_theta: float) -> int:
        """Rotation bin of the object's turn between pick and place."""
        turn = geometry.image_angle(place_theta - pick_theta)
        return geometry.angle_to_bin(turn, self.n_rotations)

    def pixel(self, xy) -> tuple[int, int]:
        return geometry.world_to_pixel(xy, np.asarray(self.bounds), self.pixel_size)

    def labels(self, batch: dict, device: str = "cpu") -> dict:
        """The training labels of a dataset batch (``etn.data.dataset``): pick and place cells
        (already in pixels, augmented), and the pick-angle and place-rotation bins of its yaws."""
        import torch

        pick_theta = batch["pick_theta"].tolist()
        place_theta = batch["place_theta"].tolist()
        return {
            "pick_uv": batch["pick_uv"].to(device),
            "place_uv": batch["place_uv"].to(device),
            "place_bin": torch.tensor([self.place_bin(a, b) for a, b in zip(pick_theta, place_theta)],
                                      dtype=torch.long, device=device),
            "pick_bin": torch.tensor([self.pick_bin(a) for a in pick_theta], dtype=torch.long, device=device),
        }

    # -- labels -> world ---------------------------------------------------
    def pick_theta(self, pick_bin: int | None) -> float:
        """World yaw of a pick-angle bin (0 for suction, which has no bin)."""
        if pick_bin is None:
            return 0.0
        return geometry.wrap_angle(-geometry.bin_to_angle(pick_bin, self.n_pick_angles, period=math.pi))

    def place_theta(self, pick_theta: float, place_bin: int) -> float:
        turn_image = place_bin * 2.0 * math.pi / self.n_rotations
        return geometry.wrap_angle(pick_theta - turn_image)

    def world_xy(self, uv) -> tuple[float, float]:
        return geometry.pixel_to_world(uv, np.asarray(self.bounds), self.pixel_size)

    # -- pose vectors (regression agents) ---------------------------------
    @property
    def center(self) -> tuple[float, float]:
        """World (x, y) of the workspace's centre, the origin of the pose vectors."""
        b = np.asarray(self.bounds, dtype=np.float64)
        return float(b[0].mean()), float(b[1].mean())

    def pose_targets(self, batch: dict, device: str = "cpu"):
        """(B, 8) float32 action vectors of a dataset batch (``pick_xy``, ``pick_theta``,
        ``place_xy``, ``place_theta``, after augmentation): the pick's pose vector, then the
        place's position with the turn ``place_theta - pick_theta`` (module docstring)."""
        import torch

        c = torch.tensor(self.center, dtype=torch.float32)
        pick_theta = batch["pick_theta"].float()
        angles = {"pick": pick_theta, "place": batch["place_theta"].float() - pick_theta}
        parts = []
        for key in ("pick", "place"):
            xy = (batch[f"{key}_xy"].float() - c) / POSE_SCALE
            parts += [xy, torch.cos(angles[key])[:, None], torch.sin(angles[key])[:, None]]
        return torch.cat(parts, dim=1).to(device)

    def pose_from_vector(self, v) -> tuple[float, float, float]:
        """World (x, y, theta) of a pose vector (4 numbers); x, y clipped into the workspace."""
        v = np.asarray(v, dtype=np.float64).reshape(POSE_DIM)
        b = np.asarray(self.bounds, dtype=np.float64)
        cx, cy = self.center
        x = float(np.clip(cx + POSE_SCALE * v[0], b[0, 0], b[0, 1] - 1e-6))
        y = float(np.clip(cy + POSE_SCALE * v[1], b[1, 0], b[1, 1] - 1e-6))
        return x, y, geometry.wrap_angle(float(np.arctan2(v[3], v[2])))

    def action_from_vector(self, v) -> dict:
        """An action vector (8 numbers: the pick's pose vector, then the place's with the turn as
        its angle) -> world action, the place's yaw the pick's plus the turn."""
        v = np.asarray(v, dtype=np.float64).reshape(ACTION_DIM)
        pick = self.pose_from_vector(v[:POSE_DIM])
        qx, qy, turn = self.pose_from_vector(v[POSE_DIM:])
        return {"pick": pick, "place": (qx, qy, geometry.wrap_angle(pick[2] + turn))}

    def decode(self, pick_uv, pick_bin, place_uv, place_bin) -> dict:
        """Network argmaxes -> ``{"pick": (x, y, theta), "place": (x, y, theta)}``."""
        pick_theta = self.pick_theta(pick_bin)
        px, py = self.world_xy(pick_uv)
        qx, qy = self.world_xy(place_uv)
        return {
            "pick": (px, py, pick_theta),
            "place": (qx, qy, self.place_theta(pick_theta, place_bin)),
        }
