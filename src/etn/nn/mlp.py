"""A plain multi-layer perceptron, the body of the regression baselines' heads."""

from __future__ import annotations

from collections.abc import Sequence

from torch import nn


def mlp(in_features: int, hidden: Sequence[int], activate_last: bool = True) -> nn.Sequential:
    """Linear layers ``in_features -> hidden[0] -> ... -> hidden[-1]``, each followed by a ReLU
    (the last one too unless ``activate_last`` is False). (B, in_features) -> (B, hidden[-1])."""
    if not hidden:
        raise ValueError("an MLP needs at least one layer width")
    layers: list[nn.Module] = []
    width = int(in_features)
    for i, h in enumerate(hidden):
        layers.append(nn.Linear(width, int(h)))
        if activate_last or i < len(hidden) - 1:
            layers.append(nn.ReLU())
        width = int(h)
    return nn.Sequential(*layers)
