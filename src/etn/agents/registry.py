"""Agents by name: the paper's agents, ablations, group sizes and baselines, and ``build_agent``.

``AGENTS`` names the agents (``AgentSpec``). An agent's ``kind`` says how it is built
(``BUILDERS``: kind -> builder):

* ``"pick-place"``: the Transporter family (``etn.agents.agent.Agent``): a pick/place network
  combination; ``build_networks(name, size)`` builds its modules
  (``etn.models.registry.build_models``: their roles and conventions), with the ``ActionCoder``
  of those networks, picking the gripper variant when the task uses the parallel-jaw gripper;
* ``"form2fit"``: Form2Fit (``etn.agents.form2fit``);
* ``"conv-mlp"``: Conv-MLP (``etn.agents.regression``);
* ``"gt-state"``, ``"gt-state-2step"``: the GT-State MLPs on the task's ground-truth state
  (``etn.agents.regression``; the state's slot count comes from the run's config,
  ``TrainConfig.state_slots``).

``build_agent(config)`` builds the agent and coder of a run config; ``inputs_of(name)`` says
what an agent reads ("image", "goal" or "state") without building it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch.nn as nn

from etn.agents.actions import ACTION_DIM, POSE_DIM, ActionCoder
from etn.agents.agent import Agent, BaseAgent
from etn.config import DEFAULT_LR
from etn.models.registry import build_models, model_config

#: How each kind of agent is built (see the module docstring).
KINDS = ("pick-place", "form2fit", "conv-mlp", "gt-state", "gt-state-2step")


@dataclass(frozen=True)
class AgentSpec:
    """What an agent is.

    kind: how it is built (``KINDS``). For "pick-place" agents: pick, place: "equivariant" or
    "transporter"; gripper: parallel-jaw (pick angle) or suction; group_order: C_n of the
    equivariant parts' hidden layers (paper: 6); goal: None, or how a goal image o_g conditions
    the networks ("stack": o_t || o_g as every network's input; "split": Transporter-Goal-Split),
    see ``etn.models.registry.GOALS``. The other kinds ignore those fields. lr: Adam's learning
    rate when a run does not set one (``TrainConfig.lr`` None; ``etn train`` without ``--lr``).
    """

    name: str
    pick: str | None = None
    place: str | None = None
    gripper: bool = False
    group_order: int = 6
    description: str = ""
    goal: str | None = None
    kind: str = "pick-place"
    lr: float = DEFAULT_LR

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"agent {self.name!r}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")

    @property
    def inputs(self) -> str:
        """What the agent reads (``etn.agents.agent.INPUTS``): "image", "goal" (o_t || o_g) or
        "state" (the ground-truth state)."""
        if self.kind in ("gt-state", "gt-state-2step"):
            return "state"
        return "goal" if self.goal is not None else "image"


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
        # Its place logits multiply three networks' features: fitting one goal-four-blocks sample
        # (lite, 40 Adam steps), 1e-3 spiked to a loss of 19 where 3e-4 fell from 14.4 to 0.0.
        AgentSpec("transporter-goal-split", "transporter", "transporter", goal="split", lr=3e-4,
                  description="goal-conditioned baseline: goal features gate the Transporter's place"),
        AgentSpec(
            "transporter-gripper",
            "transporter",
            "transporter",
            gripper=True,
            description="parallel jaw: pick on 18 rotated inputs + place",
        ),
        # The other baselines of Table 1 (numbers of Zeng et al. 2020).
        AgentSpec("form2fit", kind="form2fit",
                  description="Form2Fit: pick / place affordances, descriptors matched across 36 rotations"),
        AgentSpec("conv-mlp", kind="conv-mlp",
                  description="Conv-MLP: conv encoder + spatial soft-argmax + MLP regressing the poses"),
        AgentSpec("gt-state-mlp", kind="gt-state",
                  description="GT-State MLP: MLP on ground-truth object poses regressing the poses"),
        AgentSpec("gt-state-mlp-2step", kind="gt-state-2step",
                  description="GT-State MLP 2-step: pick MLP, then place MLP given the pick"),
    )
}


def agent_names() -> list[str]:
    return list(AGENTS)


def spec(name: str) -> AgentSpec:
    """The ``AgentSpec`` of ``name``; ``ValueError`` listing the valid names."""
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; expected one of {', '.join(AGENTS)}")
    return AGENTS[name]


def inputs_of(name: str) -> str:
    """What agent ``name`` reads (``AgentSpec.inputs``), without building it."""
    return spec(name).inputs


def unused_settings(name: str) -> tuple[str, ...]:
    """The equivariant networks' ``TrainConfig`` settings that agent ``name``'s networks never
    see: "padding" and "unet_head_input" reach only equivariant parts (the Transporter parts
    zero-pad, as in Ravens, and have no equivariant U-Net; the other kinds have neither),
    "place_border" only an equivariant place."""
    s = spec(name)
    pick_place = s.kind == "pick-place"
    unused = []
    if not (pick_place and "equivariant" in (s.pick, s.place)):
        unused += ["padding", "unet_head_input"]
    if not (pick_place and s.place == "equivariant"):
        unused.append("place_border")
    return tuple(unused)


def recorded_unet_head(name: str, recorded: str | None) -> str | None:
    """The U-Net head (``TrainConfig.unet_head_input``) a result of agent ``name`` was measured
    with, given what its record says (``recorded``, None where it says nothing): None for an
    agent without an equivariant U-Net, "relu" for one whose record predates the setting."""
    if "unet_head_input" in unused_settings(name):
        return None
    return recorded or "relu"


def build_networks(name: str, size: str = "default", **model_fields: str | None) -> dict[str, nn.Module]:
    """The modules ("pick", "place", maybe "pick_angle") of pick-place agent ``name`` at ``size``;
    ``model_fields``: the equivariant parts' ``ModelConfig`` fields a run sets
    (``TrainConfig.model_fields``: padding, place_border, unet_head_input; None or absent: ModelConfig's
    default)."""
    s = spec(name)
    if s.kind != "pick-place":
        raise ValueError(f"agent {name!r} is a {s.kind} agent, not a pick/place network combination; "
                         "build it with build_agent")
    return build_models(s.pick, s.place, gripper=s.gripper, size=size, group_order=s.group_order, goal=s.goal,
                        **model_fields)


def _pick_place(s: AgentSpec, config) -> tuple[Agent, ActionCoder]:
    name = s.name
    if config.gripper and not s.gripper:
        gripper_name = f"{name}-gripper"
        if gripper_name not in AGENTS:
            raise ValueError(f"agent {name!r} has no parallel-jaw gripper variant")
        name = gripper_name
    models = build_networks(name, config.size, **config.model_fields())
    agent = Agent(pick=models["pick"], place=models["place"], angle=models.get("pick_angle"),
                  goal_conditioned=spec(name).goal is not None)
    return agent, ActionCoder.for_networks(models)


def _form2fit(s: AgentSpec, config) -> tuple[BaseAgent, ActionCoder]:
    from etn.agents.form2fit import Form2FitAgent
    from etn.models.form2fit import AffordanceFCN, DescriptorFCN

    if config.gripper:
        raise ValueError(f"agent {s.name!r} is a suction agent (Form2Fit's suction picks): "
                         f"{config.task} uses the parallel-jaw gripper")
    cfg = model_config(config.size)  # the Transporter's rotations and crop, for the same place bins
    agent = Form2FitAgent(AffordanceFCN(config.size), AffordanceFCN(config.size),
                          DescriptorFCN(config.size, n_rotations=cfg.n_rotations, crop_size=cfg.crop_size))
    return agent, ActionCoder(n_rotations=cfg.n_rotations)


def _conv_mlp(s: AgentSpec, config) -> tuple[BaseAgent, ActionCoder]:
    from etn.agents.regression import ConvMLPAgent
    from etn.models.regression import ConvMLP

    return ConvMLPAgent(ConvMLP(config.size, dim=ACTION_DIM)), ActionCoder()


def _gt_state(s: AgentSpec, config) -> tuple[BaseAgent, ActionCoder]:
    from etn import state as gt
    from etn.agents.regression import StateMLPAgent
    from etn.models.regression import MixtureMLP

    n = int(getattr(config, "state_slots", 0) or 0)
    if n < 1:
        raise ValueError(f"agent {s.name!r} needs the task's ground-truth state layout: the run config has "
                         f"state_slots={n} (set by `etn train` from the task)")
    coder = ActionCoder()
    features = n * gt.N_FEATURES
    if s.kind == "gt-state":
        return StateMLPAgent(n, coder.center, MixtureMLP(features, ACTION_DIM)), coder
    return StateMLPAgent(n, coder.center, MixtureMLP(features, POSE_DIM),
                         MixtureMLP(features + POSE_DIM, POSE_DIM)), coder


#: kind -> builder ``(spec, config) -> (agent, coder)``.
BUILDERS: dict[str, Callable] = {"pick-place": _pick_place, "form2fit": _form2fit, "conv-mlp": _conv_mlp,
                                 "gt-state": _gt_state, "gt-state-2step": _gt_state}


def build_agent(config) -> tuple[BaseAgent, ActionCoder]:
    """The agent and action coder of a ``TrainConfig`` (fields agent, size, gripper, state_slots).

    The coder's bin counts are those of the networks built (their one source). The agent runs
    its networks at the config's ``precision`` (``BaseAgent.precision``).
    """
    s = spec(config.agent)
    agent, coder = BUILDERS[s.kind](s, config)
    agent.precision = config.precision
    return agent, coder
