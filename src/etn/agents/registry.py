"""Agents by name: the paper's agents, ablations and group sizes, and ``build_agent``.

``AGENTS`` names the pick/place network combinations (``AgentSpec``);
``build_networks(name, size)`` builds one's modules (``etn.models.registry.build_models``:
their roles and conventions); ``build_agent(config)`` assembles them into an ``Agent``
with the ``ActionCoder`` of those networks, picking the gripper variant when the task
uses the parallel-jaw gripper.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch.nn as nn

from etn.agents.actions import ActionCoder
from etn.agents.agent import Agent
from etn.models.registry import build_models


@dataclass(frozen=True)
class AgentSpec:
    """Which pick and place models an agent uses.

    pick, place: "equivariant" or "transporter". gripper: parallel-jaw (pick angle) or
    suction. group_order: C_n of the equivariant parts' hidden layers (paper: 6). goal:
    None, or how a goal image o_g conditions the networks ("stack": o_t || o_g as every
    network's input; "split": Transporter-Goal-Split), see ``etn.models.registry.GOALS``.
    """

    name: str
    pick: str
    place: str
    gripper: bool = False
    group_order: int = 6
    description: str = ""
    goal: str | None = None


AGENTS: dict[str, AgentSpec] = {
    s.name: s
    for s in (
        AgentSpec("equivariant", "equivariant", "equivariant", description="Equivariant Transporter (C6)"),
        AgentSpec("transporter", "transporter", "transporter", description="Transporter Net baseline"),
        AgentSpec("equivariant-pick", "equivariant", "transporter", description="ablation: equivariant pick only"),
        AgentSpec("equivariant-place", "transporter", "equivariant", description="ablation: equivariant place only"),
        AgentSpec("equivariant-c4", "equivariant", "equivariant", group_order=4, description="group ablation C4"),
        AgentSpec("equivariant-c8", "equivariant", "equivariant", group_order=8, description="group ablation C8"),
        AgentSpec(
            "equivariant-gripper",
            "equivariant",
            "equivariant",
            gripper=True,
            description="parallel jaw: f_p + f_theta (C36/C2) + place",
        ),
        AgentSpec("equivariant-goal-stack", "equivariant", "equivariant", goal="stack",
                  description="goal-conditioned: Equivariant Transporter on o_t || o_g"),
        AgentSpec("transporter-goal-stack", "transporter", "transporter", goal="stack",
                  description="goal-conditioned baseline: Transporter on o_t || o_g"),
        AgentSpec("transporter-goal-split", "transporter", "transporter", goal="split",
                  description="goal-conditioned baseline: goal features gate the Transporter's place"),
        AgentSpec(
            "transporter-gripper",
            "transporter",
            "transporter",
            gripper=True,
            description="parallel jaw: pick on 18 rotated inputs + place",
        ),
    )
}


def agent_names() -> list[str]:
    return list(AGENTS)


def spec(name: str) -> AgentSpec:
    """The ``AgentSpec`` of ``name``; ``ValueError`` listing the valid names."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; expected one of {', '.join(AGENTS)}")
    return AGENTS[name]


def build_networks(name: str, size: str = "default") -> dict[str, nn.Module]:
    """The modules ("pick", "place", maybe "pick_angle") of agent ``name`` at ``size``."""
    s = spec(name)
    return build_models(s.pick, s.place, gripper=s.gripper, size=size, group_order=s.group_order, goal=s.goal)


def build_agent(config) -> tuple[Agent, ActionCoder]:
    """The agent and action coder of a ``TrainConfig`` (fields agent, size, gripper).

    The coder's bin counts are those of the networks built (their one source).
    """
    name = config.agent
    if config.gripper and not spec(name).gripper:
        gripper_name = f"{name}-gripper"
        if gripper_name not in AGENTS:
            raise ValueError(f"agent {name!r} has no parallel-jaw gripper variant")
        name = gripper_name
    models = build_networks(name, config.size)
    agent = Agent(pick=models["pick"], place=models["place"], angle=models.get("pick_angle"),
                  goal_conditioned=spec(name).goal is not None)
    return agent, ActionCoder.for_networks(models)
