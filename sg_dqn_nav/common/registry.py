"""The one registry of methods: a row per method with every fact that code elsewhere would otherwise branch on by
name. Torch-free and import-free on purpose (the CLI builds its choices from it before anything loads torch).

Adding a method is one module under ``sg_dqn_nav/methods/`` (its networks, decision and learner; it exposes
``make_policy`` and, if it learns, ``Learner``) and one row here; ``sg_dqn_nav.methods.make_policy`` /
``make_learner`` find the module through the row, and the policy contract test runs over every row.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    """One method: its name (``--policy``), its place in the paper's tables and what it is."""

    name: str
    """``sg-dqn-nav evaluate --policy NAME``, the shipped model's file stem, the checkpoints' ``policy``."""
    label: str
    """The paper's name for it (tables, figures)."""
    color: str
    """Its colour in figures (matplotlib name)."""
    module: str
    """Its implementation, ``sg_dqn_nav.methods.<module>``."""
    learns: str | None
    """'Q' (a dueling Q network decided on by the rollout planner), 'V' (a value network with a one-step lookahead
    over all actions) or None (nothing learned: no checkpoint, no training)."""
    planning_depth: int | None = None
    """The rollout planner's default depth d (Q methods); None: no rollout planner."""
    fixed_depth: bool = False
    """Trained and evaluated at ``planning_depth`` only (the dueling DQN, SG-DQN at d = 0 without a model)."""
    models_humans: bool = False
    """Trains a model of the humans' next states with its value (SG-DQN's environment model, MP-RGL's predictor)."""
    input_frames: tuple[str, ...] = ("goal", "reference")
    """The input frames it can be trained in (``crowd_sim_node.frames.INPUT_FRAMES``)."""

    @property
    def learned(self) -> bool:
        return self.learns is not None


#: Every method, in the order of the paper's Tables I/II.
METHODS: dict[str, Method] = {m.name: m for m in (
    Method("orca", "ORCA", "tab:gray", "orca", learns=None, input_frames=()),
    Method("lm_sarl", "LM-SARL", "tab:blue", "lm_sarl", learns="V"),
    Method("mp_rgl", "MP-RGL-Onestep", "tab:orange", "mp_rgl", learns="V", models_humans=True,
           input_frames=("goal", "reference", "translated")),
    Method("dueling_dqn", "dueling DQN", "tab:green", "dueling_dqn", learns="Q", planning_depth=0, fixed_depth=True),
    Method("sg_dqn", "SG-DQN", "tab:red", "sg_dqn", learns="Q", planning_depth=1, models_humans=True),
)}

#: The methods of the paper's Tables I/II, in its order.
TABLE_POLICIES = tuple(METHODS)
#: Policies trained by ``sg-dqn-nav train``.
LEARNED_POLICIES = tuple(name for name, m in METHODS.items() if m.learned)
#: The learned policies whose network is a value V(s) with a one-step lookahead (the others learn Q).
VALUE_POLICIES = tuple(name for name, m in METHODS.items() if m.learns == "V")
#: Every policy ``evaluate``, ``table`` and the planner node accept.
POLICY_NAMES = TABLE_POLICIES
#: How tables and figures name the methods (the paper's names).
METHOD_LABELS = {name: m.label for name, m in METHODS.items()}


def method(name: str) -> Method:
    """The registry row of ``name``; a ValueError lists the choices for an unknown one."""
    if name not in METHODS:
        raise ValueError(f"unknown policy {name!r}: choose one of {POLICY_NAMES}")
    return METHODS[name]
