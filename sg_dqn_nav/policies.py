"""Policy registry: a name (as in ``sg-dqn-nav evaluate --policy``) to a ready policy object."""
from __future__ import annotations

from pathlib import Path

from crowd_sim_node.config import SimConfig

from .names import LEARNED_POLICIES, POLICY_NAMES
from .orca_policy import OrcaPolicy
from .policy import Policy


def make_policy(name: str, cfg: SimConfig, model: str | Path | None = None,
                planning_depth: int | None = None, planning_width: int = 10) -> Policy:
    """Build the policy ``name`` for the simulator config ``cfg``.

    :param model: a checkpoint for learned policies (default: the shipped model of the scenario).
    :param planning_depth: SG-DQN planning depth d (default 1 for sg_dqn; dueling_dqn is always 0).
    :param planning_width: planning width k (default 10).
    """
    if name == "orca":
        if model:
            raise ValueError("policy 'orca' takes no --model")
        return OrcaPolicy(time_step=cfg.time_step, orca=cfg.orca)
    if name in LEARNED_POLICIES:
        from .sgdqn import SGDQNPolicy, shipped_model

        depth = 0 if name == "dueling_dqn" else (1 if planning_depth is None else planning_depth)
        if name == "dueling_dqn" and planning_depth not in (None, 0):
            raise ValueError("dueling_dqn is SG-DQN at planning depth 0; use --policy sg_dqn for depth > 0")
        path = model or shipped_model(cfg.scenario)
        return SGDQNPolicy.from_file(path, depth=depth, width=planning_width,
                                     expect_scenario=cfg.scenario, name=name)
    raise ValueError(f"unknown policy {name!r}: choose one of {POLICY_NAMES}")
