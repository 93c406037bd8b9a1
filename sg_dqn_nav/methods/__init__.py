"""The methods, one room each: ``sg_dqn`` (a small package), ``dueling_dqn``, ``lm_sarl``, ``mp_rgl`` and ``orca``, with
what the two value methods share in ``value_lookahead``. Each module exposes

- ``make_policy(cfg, model=None, planning_depth=None, planning_width=None, terminal_mask=None)``: a ready
  :class:`sg_dqn_nav.common.policy.Policy` for the simulator config ``cfg``, refusing arguments that do not apply;
- ``Learner`` (learned methods): a :class:`sg_dqn_nav.common.learner.SeedStackLearner` for S seeds.

:func:`make_policy` and :func:`make_learner` find the module through the method's row in
``sg_dqn_nav.common.registry``; nothing else names a method to choose its behaviour. This package's own import is
torch-free (the modules load when first asked for).
"""
from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

from crowd_sim_node.config import SimConfig

from ..common.policy import Policy
from ..common.registry import LEARNED_POLICIES, method


def method_module(name: str) -> ModuleType:
    """The implementation module of the registered method ``name``."""
    return importlib.import_module(f"{__name__}.{method(name).module}")


def make_policy(name: str, cfg: SimConfig, model: str | Path | None = None,
                planning_depth: int | None = None, planning_width: int | None = None,
                terminal_mask: bool | None = None) -> Policy:
    """Build the policy ``name`` (as in ``sg-dqn-nav evaluate --policy``) for the simulator config ``cfg``.

    :param model: a checkpoint for learned policies (default: the policy's shipped model of the scenario,
        ``sg_dqn_nav/models/<policy>_<scenario>.pt``); ORCA takes none.
    :param planning_depth: SG-DQN planning depth d (default: the registry row's, 1 for sg_dqn; dueling_dqn is always
        0; an sg_dqn checkpoint at depth 0 is the "SG-DQN evaluated at d = 0" ablation); value methods take none.
    :param planning_width: planning width k (default ``PlannerConfig.width``, 10).
    :param terminal_mask: stop the bootstrap after a predicted collision or arrival (default: True for the Q
        methods' planner, ``PlannerConfig.terminal_mask``; False for the value methods' lookahead, as the
        reference code); an evaluation-time switch.
    """
    return method_module(name).make_policy(cfg, model, planning_depth=planning_depth, planning_width=planning_width,
                                           terminal_mask=terminal_mask)


def make_learner(policy: str, train_cfg, sim_cfg: SimConfig, seeds: list[int]):
    """The learner of ``policy`` for these seeds (its module's ``Learner``)."""
    if policy not in LEARNED_POLICIES:
        raise ValueError(f"no trainer for policy {policy!r}: trainable policies are {LEARNED_POLICIES}")
    return method_module(policy).Learner(train_cfg, sim_cfg, seeds)
