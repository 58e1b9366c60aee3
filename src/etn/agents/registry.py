"""Agents by name: ``build_agent(config)`` -> (Agent, ActionCoder).

The pick/place network combinations (the paper's agents, ablations and group
sizes) are listed in ``etn.models.registry.AGENTS``; this module assembles them
into an ``Agent`` and picks the gripper variant when the task uses the
parallel-jaw gripper.
"""

from __future__ import annotations

from etn.agents.actions import ActionCoder
from etn.agents.agent import Agent
from etn.models.registry import AGENTS, build_models


def build_agent(config) -> tuple[Agent, ActionCoder]:
    """The agent and action coder of a ``TrainConfig`` (fields agent, size, gripper)."""
    name = config.agent
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; expected one of {', '.join(AGENTS)}")
    if config.gripper and not AGENTS[name].gripper:
        gripper_name = f"{name}-gripper"
        if gripper_name not in AGENTS:
            raise ValueError(f"agent {name!r} has no parallel-jaw gripper variant")
        name = gripper_name
    models = build_models(name, config.size)
    agent = Agent(pick=models["pick"], place=models["place"], angle=models.get("pick_angle"))
    # The bin counts come from the networks that were built (one source); a config that
    # says otherwise (e.g. hand-edited) would silently rescale every decoded angle.
    n_rotations = models["place"].n_rotations
    n_pick_angles = getattr(models.get("pick_angle"), "m", None) or getattr(models["pick"], "n_angles", None)
    for field, built in (("n_rotations", n_rotations), ("n_pick_angles", n_pick_angles)):
        said = getattr(config, field, None)
        if built is not None and said is not None and int(said) != int(built):
            raise ValueError(f"config says {field}={said}, but the {name} networks have {built}; "
                             "the config was edited or belongs to another model")
    coder = ActionCoder(n_rotations=n_rotations, n_pick_angles=n_pick_angles or config.n_pick_angles)
    return agent, coder
