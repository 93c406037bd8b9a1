"""Slow: a short seeded training run learns something (run with `scripts/test.sh -m slow`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.metrics import compute_metrics
from sg_dqn_nav.evaluate import run_batched_episodes
from sg_dqn_nav.methods.sg_dqn.networks import DuelingQNetwork, EnvironmentModel
from sg_dqn_nav.methods.sg_dqn.policy import Checkpoint, SGDQNPolicy, load_checkpoint
from sg_dqn_nav.training.config import TrainConfig
from sg_dqn_nav.training.train import train


def greedy_val_return(ck: Checkpoint, cases: list[int]) -> float:
    policy = SGDQNPolicy(ck, depth=0)

    def batch_policy(robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        return np.stack([policy.predict(r, h) for r, h in zip(robot, humans)])

    cfg = ck.sim_config
    records = run_batched_episodes(batch_policy, cfg, "val", cases)
    return compute_metrics(records, cfg.time_limit, cfg.time_step)["avg_return"]


@pytest.mark.slow
def test_short_training_improves_the_greedy_q_policy(tmp_path: Path):
    cfg = TrainConfig(episodes=300, val_interval=300, target_update_episodes=100, val_cases=10, seed=7)
    train(cfg, tmp_path, progress=False)
    torch.manual_seed(cfg.seed)  # the same initial weights as the run
    q, m = DuelingQNetwork(), EnvironmentModel()
    untrained = Checkpoint(q.eval(), m.eval(), SimConfig(), q.cfg, {})
    trained = load_checkpoint(tmp_path / "last.pt")
    cases = list(range(30))
    before, after = greedy_val_return(untrained, cases), greedy_val_return(trained, cases)
    assert after > before + 0.2, (before, after)  # seeded run: -1.39 -> 1.32 on this machine (success 0.10 -> 0.47)


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["lm_sarl", "mp_rgl", "dueling_dqn"])
def test_short_training_improves_every_baseline(tmp_path: Path, policy: str):
    """A seeded 300-episode run of each baseline through the one trainer beats its own untrained network
    (episode 0's checkpoint) on 30 validation cases, with the decision `evaluate` uses."""
    from sg_dqn_nav.training.selection import validate_checkpoint

    cfg = TrainConfig(policy=policy, episodes=300, val_interval=300, target_update_episodes=100, val_cases=10,
                      seed=7, planning_depth=0 if policy == "dueling_dqn" else 1)
    train(cfg, tmp_path, progress=False)
    before = validate_checkpoint(tmp_path / "ckpt_0.pt", 30)
    after = validate_checkpoint(tmp_path / "last.pt", 30)
    assert after["avg_return"] > before["avg_return"] + 0.2, (before, after)
