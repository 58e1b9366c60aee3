"""The regression baselines: Conv-MLP and the GT-State MLPs (one and two steps).

They regress the action's poses as pose vectors (``etn.agents.actions``: per pose
``((x - cx) / POSE_SCALE, (y - cy) / POSE_SCALE, cos theta, sin theta)``) with a Gaussian
mixture (``etn.nn.mdn``), trained by its negative log-likelihood on the augmented
demonstrations (the dataset moves images, state and poses by one SE(2) transform); a
decision is the mean of the most probable component, decoded to world poses with the
positions clipped into the workspace.

* ``ConvMLPAgent`` (``inputs = "image"``): ``etn.models.regression.ConvMLP`` on the
  heightmap -> the 8 numbers of the action (pick, then place).
* ``StateMLPAgent`` (``inputs = "state"``): an MLP on the ground-truth state (``etn.state``,
  obs["state"] (S, 8), encoded by ``state_features``) instead of images. One step: state ->
  the 8 numbers of the action. Two steps: state -> the pick's 4, then (state, pick) -> the
  place's 4, the second MLP conditioned on the demonstrated pick in training and on its own
  predicted pick when acting (Zeng et al.'s GT-State MLP 2-step).

The loss is the mixture's mean negative log-likelihood per sample (two steps: the sum of
the pick's and of the place's); it is negative once the mixture is sharper than unit spread.
"""

from __future__ import annotations

import numpy as np
import torch

from etn import state as gt
from etn.agents.actions import POSE_DIM, POSE_SCALE, ActionCoder
from etn.agents.agent import BaseAgent, finite_logits
from etn.models.regression import ConvMLP, MixtureMLP
from etn.nn import mdn

#: Metres per unit of the state's sizes in ``state_features``.
SIZE_SCALE = 0.1


def state_features(state: torch.Tensor, center: tuple[float, float]) -> torch.Tensor:
    """The state (B, S, 8) as an MLP input (B, S * 8): x, y relative to ``center`` in units of
    ``POSE_SCALE``, sizes in units of ``SIZE_SCALE``, cos / sin / present unchanged; absent
    rows stay zero."""
    if state.dim() != 3 or state.shape[2] != gt.N_FEATURES:
        raise ValueError(f"expected a state batch (B, S, {gt.N_FEATURES}), got {tuple(state.shape)}")
    present = state[..., gt.PRESENT:gt.PRESENT + 1]
    xy = (state[..., gt.X:gt.Y + 1] - torch.tensor(center, dtype=state.dtype, device=state.device)) / POSE_SCALE
    sizes = state[..., gt.SX:gt.SZ + 1] / SIZE_SCALE
    rows = torch.cat((xy * present, state[..., gt.COS:gt.SIN + 1], sizes, present), dim=-1)
    return rows.flatten(1)


def _decision(coder: ActionCoder, v: np.ndarray) -> dict:
    action = coder.action_from_vector(v)
    return {"action": action, "vector": v, "pick_uv": coder.pixel(action["pick"][:2]),
            "place_uv": coder.pixel(action["place"][:2]), "pick_bin": None, "place_bin": None}


class ConvMLPAgent(BaseAgent):
    """Conv-MLP: heightmap -> mixture over the action's 8 numbers (module docstring)."""

    def __init__(self, net: ConvMLP):
        super().__init__("image")
        self.net = net

    def training_batch(self, batch: dict, coder, device) -> tuple:
        return self.batch_images(batch, device), {"action": coder.pose_targets(batch, device)}

    def loss(self, x: torch.Tensor, labels: dict) -> tuple[torch.Tensor, dict]:
        loss = mdn.nll(self.net(x), labels["action"])
        return loss, {"loss/action": loss.detach(), "loss": loss.detach()}

    @torch.no_grad()
    def plan(self, x: torch.Tensor, coder) -> dict:
        if x.shape[0] != 1:
            raise ValueError(f"plan takes a batch of one observation, got {x.shape[0]}")
        v = finite_logits(mdn.mode(self.net(x)), "Conv-MLP")[0]
        return _decision(coder, v.cpu().numpy())


class StateMLPAgent(BaseAgent):
    """GT-State MLP (one step) or GT-State MLP 2-step on ``n_slots`` state rows (module docstring).

    ``nets``: one ``MixtureMLP`` (S * 8 -> 8) for one step; two, ``pick`` (S * 8 -> 4) and
    ``place`` (S * 8 + 4 -> 4), for two steps. ``center``: the workspace centre (the coder's).
    """

    def __init__(self, n_slots: int, center: tuple[float, float], pick: MixtureMLP,
                 place: MixtureMLP | None = None):
        super().__init__("state")
        self.n_slots = int(n_slots)
        self.center = (float(center[0]), float(center[1]))
        self.pick = pick  # one step: the whole action
        self.place = place
        self.two_step = place is not None

    def features(self, state: torch.Tensor) -> torch.Tensor:
        if state.dim() != 3 or state.shape[1] != self.n_slots:
            raise ValueError(f"this agent takes states of {self.n_slots} slots, got {tuple(state.shape)}")
        return state_features(state, self.center)

    def training_batch(self, batch: dict, coder, device) -> tuple:
        if "state" not in batch:
            raise ValueError("the batch has no ground-truth 'state' (regenerate the demonstrations with `etn demos`)")
        return self.features(batch["state"].to(device)), {"action": coder.pose_targets(batch, device)}

    def observation_input(self, obs: dict, device) -> torch.Tensor:
        state = torch.as_tensor(np.asarray(obs["state"], dtype=np.float32))[None]
        return self.features(state.to(device))

    def loss(self, x: torch.Tensor, labels: dict) -> tuple[torch.Tensor, dict]:
        target = labels["action"]
        if not self.two_step:
            loss = mdn.nll(self.pick(x), target)
            return loss, {"loss/action": loss.detach(), "loss": loss.detach()}
        pick, place = target[:, :POSE_DIM], target[:, POSE_DIM:]
        pick_loss = mdn.nll(self.pick(x), pick)
        place_loss = mdn.nll(self.place(torch.cat((x, pick), dim=1)), place)  # the demonstrated pick
        total = pick_loss + place_loss
        return total, {"loss/pick": pick_loss.detach(), "loss/place": place_loss.detach(), "loss": total.detach()}

    @torch.no_grad()
    def plan(self, x: torch.Tensor, coder) -> dict:
        if x.shape[0] != 1:
            raise ValueError(f"plan takes a batch of one state, got {x.shape[0]}")
        if not self.two_step:
            v = finite_logits(mdn.mode(self.pick(x)), "GT-State MLP")
        else:
            pick = finite_logits(mdn.mode(self.pick(x)), "GT-State pick MLP")
            place = finite_logits(mdn.mode(self.place(torch.cat((x, pick), dim=1))), "GT-State place MLP")
            v = torch.cat((pick, place), dim=1)
        return _decision(coder, v[0].cpu().numpy())

