"""Mixture density network head (Bishop 1994): a Gaussian mixture over a D-dimensional target.

``MixtureDensity(in_features, dim, k)`` maps features (B, F) to the parameters of k diagonal
Gaussians: mixture logits (B, k), means (B, k, D) and log standard deviations (B, k, D)
(clamped to [LOG_STD_MIN, LOG_STD_MAX], so that the likelihood stays finite and bounded on a
single demonstration: see ``LOG_STD_MIN``). ``nll`` is the mean negative log-likelihood of
targets (B, D); ``mode`` the mean of the most probable component, the decision the regression
baselines take.

A mixture, unlike a plain regression, can keep several modes apart (two blocks that could be
picked first) instead of averaging them into a pose between the objects.
"""

from __future__ import annotations

import math

import torch
from torch import nn

#: Bounds of each component's log standard deviation. The floor, exp(-3.2) = 0.04 (1 cm and
#: ~2.3 degrees in the regression agents' pose units of 0.25 m), bounds the likelihood as Ravens'
#: MDN loss does (it clips each density at 1e8, about a 9 mm spread in its 6 numbers). With a
#: floor of exp(-7) a GT-state MLP drove its components to 0.2 mm and its loss to -26 on one
#: demonstration, and each Adam step then threw the sharp component's mean centimetres off
#: (its checkpoint after 500 steps missed the demonstrated pick by 5 cm and failed the episode;
#: with this floor it repeats the demonstration).
LOG_STD_MIN, LOG_STD_MAX = -3.2, 2.0


class MixtureDensity(nn.Module):
    """(B, in_features) -> (logits (B, k), means (B, k, dim), log_std (B, k, dim))."""

    def __init__(self, in_features: int, dim: int, k: int = 8):
        super().__init__()
        if k < 1 or dim < 1:
            raise ValueError(f"a mixture needs k >= 1 components of dim >= 1, got k={k}, dim={dim}")
        self.dim, self.k = int(dim), int(k)
        self.linear = nn.Linear(in_features, self.k * (1 + 2 * self.dim))
        # components start apart (random means), unit spread, equal weights
        nn.init.normal_(self.linear.weight, std=0.1 / math.sqrt(in_features))
        nn.init.zeros_(self.linear.bias)
        with torch.no_grad():
            self.linear.bias[self.k:self.k * (1 + self.dim)].normal_(std=0.5)

    def forward(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        b = h.shape[0]
        out = self.linear(h)
        logits = out[:, :self.k]
        means = out[:, self.k:self.k * (1 + self.dim)].view(b, self.k, self.dim)
        log_std = out[:, self.k * (1 + self.dim):].view(b, self.k, self.dim).clamp(LOG_STD_MIN, LOG_STD_MAX)
        return logits, means, log_std


def nll(params: tuple[torch.Tensor, torch.Tensor, torch.Tensor], target: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of -log p(target) under the mixture ``params``; target (B, D)."""
    logits, means, log_std = params
    z = (target[:, None, :] - means) * torch.exp(-log_std)
    log_normal = -0.5 * (z * z).sum(-1) - log_std.sum(-1) - 0.5 * means.shape[-1] * math.log(2 * math.pi)
    return -torch.logsumexp(torch.log_softmax(logits, dim=1) + log_normal, dim=1).mean()


def mode(params: tuple[torch.Tensor, torch.Tensor, torch.Tensor]) -> torch.Tensor:
    """(B, D): the mean of each sample's most probable component."""
    logits, means, _ = params
    best = logits.argmax(dim=1)
    return means[torch.arange(means.shape[0], device=means.device), best]
