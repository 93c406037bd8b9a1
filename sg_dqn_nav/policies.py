"""Policy registry: a name (as in ``sg-dqn-nav evaluate --policy``) to a ready policy object."""
from __future__ import annotations

from pathlib import Path

from crowd_sim_node.config import SimConfig

from .names import LEARNED_POLICIES, POLICY_NAMES, VALUE_POLICIES
from .orca_policy import OrcaPolicy
from .policy import Policy
from .settings import PlannerConfig


def make_policy(name: str, cfg: SimConfig, model: str | Path | None = None,
                planning_depth: int | None = None, planning_width: int | None = None,
                terminal_mask: bool | None = None) -> Policy:
    """Build the policy ``name`` for the simulator config ``cfg``.

    :param model: a checkpoint for learned policies (default: the policy's shipped model of the scenario,
        ``sg_dqn_nav/models/<policy>_<scenario>.pt``).
    :param planning_depth: SG-DQN planning depth d (default 1 for sg_dqn; dueling_dqn is always 0; an sg_dqn
        checkpoint at depth 0 is the "SG-DQN evaluated at d = 0" ablation).
    :param planning_width: planning width k (default ``PlannerConfig.width``, 10).
    :param terminal_mask: stop the bootstrap after a predicted collision or arrival (default: True for the Q
        methods' planner, ``PlannerConfig.terminal_mask``; False for the value baselines' lookahead, as the
        reference code); an evaluation-time switch.
    """
    if name == "orca":
        if model:
            raise ValueError("policy 'orca' takes no --model")
        return OrcaPolicy(time_step=cfg.time_step, orca=cfg.orca)
    if name in VALUE_POLICIES:
        from .sgdqn import shipped_model
        from .value_baselines import ValueLookaheadPolicy

        if planning_depth not in (None, 1) or planning_width not in (None, PlannerConfig.width):
            raise ValueError(f"{name} decides by a one-step lookahead over all 81 actions: it takes no "
                             f"--planning-depth / --planning-width")
        path = model or shipped_model(cfg.scenario, name)
        return ValueLookaheadPolicy.from_file(path, expect_scenario=cfg.scenario, expect_policy=name,
                                              terminal_mask=bool(terminal_mask))
    if name in LEARNED_POLICIES:
        from .sgdqn import SGDQNPolicy, shipped_model

        depth = 0 if name == "dueling_dqn" else (1 if planning_depth is None else planning_depth)
        if name == "dueling_dqn" and planning_depth not in (None, 0):
            raise ValueError("dueling_dqn is SG-DQN at planning depth 0; use --policy sg_dqn for depth > 0")
        path = model or shipped_model(cfg.scenario, name)
        width = PlannerConfig.width if planning_width is None else planning_width
        return SGDQNPolicy.from_file(path, depth=depth, width=width, expect_scenario=cfg.scenario, name=name,
                                     terminal_mask=PlannerConfig.terminal_mask if terminal_mask is None
                                     else terminal_mask)
    raise ValueError(f"unknown policy {name!r}: choose one of {POLICY_NAMES}")
