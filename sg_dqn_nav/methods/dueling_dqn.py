"""The dueling (double) DQN baseline (paper Tables I/II): SG-DQN's Q network and Q-learning at planning depth 0
(greedy = argmax Q) and no environment model (it would go unused; baselines.md §3). Its checkpoints are SG-DQN's
format with ``train_info.policy = 'dueling_dqn'``."""
from __future__ import annotations

from pathlib import Path

from crowd_sim_node.config import SimConfig

from .sg_dqn.learner import QLearner
from .sg_dqn.policy import SGDQNPolicy
from .sg_dqn.policy import make_policy as make_sg_dqn_policy


class Learner(QLearner):
    """The dueling DQN's learner: Q only, greedy = argmax Q."""

    name = "dueling_dqn"
    uses_env_model = False

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int]) -> None:
        super().__init__(train_cfg, sim_cfg, seeds, 0)


def make_policy(cfg: SimConfig, model: str | Path | None = None, planning_depth: int | None = None,
                planning_width: int | None = None, terminal_mask: bool | None = None) -> SGDQNPolicy:
    """Its checkpoint (default: the shipped one) decided at depth 0; any other depth is refused."""
    if planning_depth not in (None, 0):
        raise ValueError("dueling_dqn is SG-DQN at planning depth 0; use --policy sg_dqn for depth > 0")
    return make_sg_dqn_policy(cfg, model, 0, planning_width, terminal_mask, name="dueling_dqn")
