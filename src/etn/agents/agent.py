"""Agents: what training and the policy ask of every agent (``BaseAgent``), and the
pick/place agent of the Transporter family (``Agent``).

``BaseAgent`` is the one interface of ``etn.train``, ``etn.policy`` and ``etn.evaluate``:

* ``inputs``: what the agent reads, ``"image"`` (the RGB-D heightmap through
  ``etn.models.preprocess``), ``"goal"`` (o_t || o_g, ``preprocess_stacked``) or ``"state"``
  (the ground-truth state of ``etn.state``, ``obs["state"]``);
* ``training_batch(batch, coder, device) -> (x, labels)``: the network input and the labels of
  a dataset batch (``etn.data.dataset``), after augmentation;
* ``loss(x, labels) -> (loss, metrics)``: the scalar training loss and detached metrics
  (``"loss"``: the total; ``"loss/<term>"``: its terms);
* ``observation_input(obs, device) -> x``: one observation, already checked by
  ``etn.policy.Policy``, as a batch of one;
* ``precision`` / ``autocast()``: the arithmetic of the networks (``etn.precision``), and the
  context that training and the policy enter around ``loss`` and ``plan``;
* ``plan(x, coder) -> dict``: the decision on that batch of one: ``action``
  (``{"pick": (x, y, theta), "place": ...}``, world metres / radians), ``pick_uv`` /
  ``place_uv`` (the cells of its pick and place), ``place_bin`` (None for agents that
  regress the yaw), and the agent's maps where it has them (``pick_logits`` (H, W) or
  (A, H, W), ``place_logits`` (R, H, W), for ``etn show --policy``).

The other agents (``etn.agents.form2fit``, ``etn.agents.regression``) are ``BaseAgent`` s too;
``etn.agents.registry`` builds each kind.

``Agent``: a pick network, an optional pick-angle network and a place network.

The pick network maps the observation (B, 4, H, W) either to pick logits
(B, H, W) (suction, or the equivariant gripper whose angle comes from a
separate f_theta) or to (B, A, H, W) with one channel per pick angle (the
Transporter baseline's rotated-input gripper variant). The angle network maps
(observation, pick cell) to (B, A). The place network maps (observation, pick
cell) to (B, R, H, W) place logits over R object rotations.

Training uses cross-entropy against one-hot labels (pixel x angle), as in the
paper. ``act`` takes the argmax of each distribution in turn: pick cell, then
pick angle, then place cell and rotation.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from etn.models.preprocess import preprocess, preprocess_stacked
from etn.precision import autocast, check_precision

#: What an agent reads (``BaseAgent.inputs``).
INPUTS = ("image", "goal", "state")


class BaseAgent(nn.Module):
    """The interface every agent offers to training and to the policy (see the module docstring).

    The image input is provided here (``inputs`` "image" or "goal"); subclasses implement
    ``loss`` and ``plan`` and, for other inputs, ``training_batch`` and ``observation_input``.
    """

    def __init__(self, inputs: str = "image"):
        super().__init__()
        if inputs not in INPUTS:
            raise ValueError(f"agent inputs must be one of {INPUTS}, got {inputs!r}")
        self.inputs = inputs
        self.precision = "fp32"

    @property
    def precision(self) -> str:
        """The networks' arithmetic, one of ``etn.precision.PRECISIONS`` ("fp32" unless set)."""
        return self._precision

    @precision.setter
    def precision(self, value: str) -> None:
        self._precision = check_precision(value)

    def autocast(self):
        """The context to call ``loss`` or ``plan`` in: ``etn.precision.autocast`` at ``precision``
        on the device of the agent's parameters (a no-op for fp32). Backward runs outside it."""
        device = next((p.device for p in self.parameters()), "cpu")
        return autocast(device, self.precision)

    @property
    def goal_conditioned(self) -> bool:
        """True when the agent takes o_t || o_g (8 channels, ``preprocess_stacked``) instead of o_t."""
        return self.inputs == "goal"

    # -- inputs ------------------------------------------------------------------
    def batch_images(self, batch: dict, device) -> torch.Tensor:
        """The preprocessed images of a dataset batch: (B, 4, H, W), or (B, 8, H, W) = o_t || o_g."""
        if self.goal_conditioned:
            return preprocess_stacked(batch["color"], batch["depth"], batch["goal_color"], batch["goal_depth"], device)
        return preprocess(batch["color"], batch["depth"]).to(device)

    def training_batch(self, batch: dict, coder, device) -> tuple:
        """(network input, labels) of a dataset batch: ``batch_images`` and ``coder.labels``."""
        return self.batch_images(batch, device), coder.labels(batch, device)

    def observation_input(self, obs: dict, device) -> torch.Tensor:
        """One checked observation as the network input, a batch of one (B = 1)."""
        color, depth = np.asarray(obs["color"]), np.asarray(obs["depth"], dtype=np.float32)
        if self.goal_conditioned:
            goal = obs["goal"]
            return preprocess_stacked(color, depth, goal["color"], goal["depth"]).to(device)
        return preprocess(color, depth).to(device)

    def loss(self, x, labels: dict) -> tuple[torch.Tensor, dict]:
        raise NotImplementedError

    def plan(self, x, coder) -> dict:
        raise NotImplementedError

    # -- state for checkpoints (skip derived e2cnn tensors where the nets allow it) --
    def learnable_state_dict(self) -> dict[str, torch.Tensor]:
        state = {}
        for name, net in self.named_children():
            sub = net.learnable_state_dict() if hasattr(net, "learnable_state_dict") else net.state_dict()
            state.update({f"{name}.{k}": v for k, v in sub.items()})
        return state

    def load_learnable_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        for name, net in self.named_children():
            prefix = f"{name}."
            sub = {k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}
            if hasattr(net, "load_learnable_state_dict"):
                net.load_learnable_state_dict(sub)
            else:
                net.load_state_dict(sub)
        unknown = [k for k in state if k.split(".", 1)[0] not in dict(self.named_children())]
        if unknown:
            raise RuntimeError(f"unexpected keys in state: {unknown[:5]}")


class Agent(BaseAgent):
    """The Transporter family's agent: pick (and pick-angle) and place networks, pixel-wise
    cross-entropies, argmax decisions (the module docstring has the roles)."""

    def __init__(self, pick: nn.Module, place: nn.Module, angle: nn.Module | None = None,
                 goal_conditioned: bool = False):
        super().__init__("goal" if goal_conditioned else "image")
        self.pick = pick
        self.place = place
        self.angle = angle

    @property
    def pick_has_angles(self) -> bool:
        """True when the pick network itself outputs one channel per pick angle."""
        return getattr(self.pick, "n_angles", None) is not None

    # -- training ----------------------------------------------------------------
    def loss(self, obs: torch.Tensor, labels: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        """Cross-entropy of pick (+ angle) and place against one-hot labels.

        obs: (B, 4, H, W). labels: ``pick_uv`` (B, 2), ``place_uv`` (B, 2),
        ``place_bin`` (B,), and ``pick_bin`` (B,) for grippers.
        """
        b, _, h, w = obs.shape
        obs = cpu_layout(obs)
        pick_uv, place_uv = labels["pick_uv"], labels["place_uv"]
        pick_logits = self.pick(obs)
        if self.pick_has_angles:
            a = pick_logits.shape[1]
            target = (labels["pick_bin"] * h + pick_uv[:, 0]) * w + pick_uv[:, 1]
            pick_loss = F.cross_entropy(pick_logits.reshape(b, a * h * w), target)
        else:
            target = pick_uv[:, 0] * w + pick_uv[:, 1]
            pick_loss = F.cross_entropy(pick_logits.reshape(b, h * w), target)
        metrics = {"loss/pick": pick_loss.detach()}
        total = pick_loss
        if self.angle is not None:
            angle_loss = F.cross_entropy(self.angle(obs, pick_uv), labels["pick_bin"])
            metrics["loss/angle"] = angle_loss.detach()
            total = total + angle_loss
        place_logits = self.place(obs, pick_uv)  # (B, R, H, W)
        r = place_logits.shape[1]
        target = (labels["place_bin"] * h + place_uv[:, 0]) * w + place_uv[:, 1]
        place_loss = F.cross_entropy(place_logits.reshape(b, r * h * w), target)
        metrics["loss/place"] = place_loss.detach()
        total = total + place_loss
        metrics["loss"] = total.detach()
        return total, metrics

    # -- inference ---------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> dict:
        """Argmax actions for a batch of one: pick cell and angle bin, place cell and bin.

        Returns plain ints plus the logits maps (for drawing heatmaps):
        ``pick_uv``, ``pick_bin`` (None for suction), ``place_uv``, ``place_bin``,
        ``pick_logits`` (H, W), ``place_logits`` (R, H, W).
        """
        if obs.shape[0] != 1:
            raise ValueError(f"act takes a batch of one observation, got {obs.shape[0]}")
        _, _, h, w = obs.shape
        obs = cpu_layout(obs)
        pick_logits = finite_logits(self.pick(obs)[0], "pick")
        pick_bin = None
        if self.pick_has_angles:
            flat = int(pick_logits.reshape(-1).argmax())
            pick_bin, cell = divmod(flat, h * w)
            pick_map = pick_logits[pick_bin]
        else:
            cell = int(pick_logits.reshape(-1).argmax())
            pick_map = pick_logits
        pick_uv = divmod(cell, w)
        uv = torch.tensor([pick_uv], dtype=torch.long, device=obs.device)
        if self.angle is not None:
            pick_bin = int(finite_logits(self.angle(obs, uv)[0], "pick-angle").argmax())
        place_logits = finite_logits(self.place(obs, uv)[0], "place")
        flat = int(place_logits.reshape(-1).argmax())
        place_bin, cell = divmod(flat, h * w)
        return {
            "pick_uv": (int(pick_uv[0]), int(pick_uv[1])),
            "pick_bin": pick_bin,
            "place_uv": divmod(cell, w),
            "place_bin": int(place_bin),
            "pick_logits": pick_map.float(),  # float32 at every precision (etn.precision)
            "place_logits": place_logits.float(),
        }

    def plan(self, x: torch.Tensor, coder) -> dict:
        """``act`` on a batch of one, with its world ``action`` (``coder.decode``)."""
        out = self.act(x)
        out["action"] = coder.decode(out["pick_uv"], out["pick_bin"], out["place_uv"], out["place_bin"])
        return out


def cpu_layout(obs: torch.Tensor) -> torch.Tensor:
    """The memory layout the networks run fastest in: channels-last on the CPU, as given elsewhere.

    oneDNN's convolutions of few channels at full resolution are much faster channels-last
    (a 72 -> 24 channel 3x3 conv at 320x160, forward + backward: 41.7 -> 29.3 ms; its 1x1 skip
    33.7 -> 4.8 ms; 2 threads). Measured interleaved on whole lite steps (2 threads, spinning
    OpenMP waits): equivariant 0.73 -> 0.63 s, Transporter 0.75 -> 0.63 s in fp32, 0.66 -> 0.54 s
    and 0.70 -> 0.51 s in bf16; acts 0.19 -> 0.18 s and 0.23 -> 0.20 s (docs/SPEED.md).
    Only the layout changes: the values agree to the convolutions' float rounding.
    """
    if obs.device.type == "cpu" and obs.dim() == 4:
        return obs.contiguous(memory_format=torch.channels_last)
    return obs


def finite_logits(logits: torch.Tensor, name: str) -> torch.Tensor:
    """``logits`` unchanged, or a RuntimeError: an argmax over NaN would look like a decision.

    The sum is finite whenever every logit is (a NaN or an infinity anywhere makes it NaN or
    infinite), so one reduction clears the common case (the place's 36 x 320 x 160 logits: 0.5
    instead of 2.5 ms); only a non-finite sum, which finite logits could also give by overflow,
    is checked element by element."""
    if not bool(torch.isfinite(logits.sum())) and not bool(torch.isfinite(logits).all()):
        bad = int((~torch.isfinite(logits)).sum())
        raise RuntimeError(f"the {name} network produced {bad} non-finite (NaN or infinite) logits; "
                           "its parameters or the observation are corrupt, refusing to act")
    return logits
