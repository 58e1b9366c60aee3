"""Form2Fit (Zakka et al. 2020), a Table 1 baseline: pick and place affordances, and descriptors
matched across rotations for the place's rotation (networks: ``etn.models.form2fit``).

Training, on the augmented demonstrations (labels: ``ActionCoder.labels``):

* pick: cross-entropy of the pick affordance's H x W logits against the demonstrated pick cell;
* place: cross-entropy of the place affordance's H x W logits against the place cell;
* match: a contrastive loss on the descriptors: the pick pixel's descriptor with its crop turned
  by each of the R angles (``DescriptorFCN.pick_descriptors``) against the place pixel's; the
  R match logits (negative squared distances / temperature) go through a cross-entropy whose
  target is the demonstrated rotation bin, so the turned source must match the place at that
  rotation and not at the others (an InfoNCE loss with the other rotations as negatives).

The loss is their sum. Acting: the argmax pick cell, the argmax place cell, and the rotation
whose turned pick descriptor is nearest the place cell's. Suction only (the pick yaw is 0, as
in Form2Fit's suction picks).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from etn.agents.agent import BaseAgent, cpu_layout, finite_logits
from etn.models.form2fit import AffordanceFCN, DescriptorFCN


class Form2FitAgent(BaseAgent):
    def __init__(self, pick: AffordanceFCN, place: AffordanceFCN, descriptor: DescriptorFCN):
        super().__init__("image")
        self.pick = pick
        self.place = place
        self.descriptor = descriptor

    def loss(self, obs: torch.Tensor, labels: dict) -> tuple[torch.Tensor, dict]:
        """obs (B, 4, H, W); labels ``pick_uv``, ``place_uv`` (B, 2) and ``place_bin`` (B,)."""
        b, _, h, w = obs.shape
        obs = cpu_layout(obs)
        pick_uv, place_uv = labels["pick_uv"], labels["place_uv"]
        pick_loss = F.cross_entropy(self.pick(obs).reshape(b, h * w), pick_uv[:, 0] * w + pick_uv[:, 1])
        place_loss = F.cross_entropy(self.place(obs).reshape(b, h * w), place_uv[:, 0] * w + place_uv[:, 1])
        match_loss = F.cross_entropy(self.descriptor.match_logits(obs, pick_uv, place_uv), labels["place_bin"])
        total = pick_loss + place_loss + match_loss
        return total, {"loss/pick": pick_loss.detach(), "loss/place": place_loss.detach(),
                       "loss/match": match_loss.detach(), "loss": total.detach()}

    @torch.no_grad()
    def plan(self, obs: torch.Tensor, coder) -> dict:
        """Pick cell, place cell, rotation bin (see the module docstring) and the world action."""
        if obs.shape[0] != 1:
            raise ValueError(f"plan takes a batch of one observation, got {obs.shape[0]}")
        _, _, h, w = obs.shape
        obs = cpu_layout(obs)
        pick_logits = finite_logits(self.pick(obs)[0], "pick affordance")
        place_logits = finite_logits(self.place(obs)[0], "place affordance")
        pick_uv = divmod(int(pick_logits.reshape(-1).argmax()), w)
        place_uv = divmod(int(place_logits.reshape(-1).argmax()), w)
        pick_t = torch.tensor([pick_uv], device=obs.device)
        place_t = torch.tensor([place_uv], device=obs.device)
        match = finite_logits(self.descriptor.match_logits(obs, pick_t, place_t)[0], "descriptor")
        place_bin = int(match.argmax())
        return {
            "pick_uv": pick_uv, "pick_bin": None, "place_uv": place_uv, "place_bin": place_bin,
            "pick_logits": pick_logits, "place_logits": place_logits[None], "match_logits": match,
            "action": coder.decode(pick_uv, None, place_uv, place_bin),
        }
