"""Choosing the checkpoint to ship: re-validate a training run's periodic checkpoints on more cases.

Training validates on the paper's 100 validation cases every 500 episodes and keeps ``best.pt``. Late in
training most checkpoints score 0.99-1.00 there, so the choice among them is decided by one or two
episodes. :func:`select_checkpoint` takes the ``top`` checkpoints by that 100-case score and runs each
on ``val_cases`` validation cases (never test cases) with the shipped planner (d = 1, k = 10); the
winner has the highest (success, average return). docs/design.md explains why this is our default.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from crowd_sim_node.config import GAMMA
from crowd_sim_node.frames import actions_to_world, to_planning_frame
from crowd_sim_node.metrics import compute_metrics

from ..common.checkpoint import checkpoint_policy, read_checkpoint
from ..common.settings import PlannerConfig
from ..evaluate import run_batched_episodes
from ..methods import make_policy


def make_batch_policy(decision, planning_actions: torch.Tensor):
    """World-frame batched policy for validation: (robot (B, 9), humans (B, N, 5)) -> (B, 2).

    :param decision: a learned policy's ``batch_decision`` (the SG-DQN planner, a one-step lookahead): its
        ``plan_batch`` decides planning-frame states of its ``input_frame``, with ``planning_actions`` its action
        table for its robot's ``kinematics``."""
    def policy(robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        rg, hg = to_planning_frame(torch.as_tensor(robot, dtype=torch.float32),
                                   torch.as_tensor(humans, dtype=torch.float32), decision.input_frame)
        a = decision.plan_batch(rg, hg, torch.ones(hg.shape[:2], dtype=torch.bool))
        return actions_to_world(planning_actions[a].double().numpy(), robot, decision.input_frame, decision.kinematics)
    return policy


_CKPT = re.compile(r"ckpt_(\d+)\.pt$")


@dataclass
class Candidate:
    path: Path
    episode: int
    val100: dict
    """The metrics stored at training time (the first 100 validation cases)."""
    val: dict | None = None
    """The metrics on ``val_cases`` validation cases (filled for the re-validated candidates)."""


def validate_checkpoint(path: str | Path, val_cases: int, depth: int | None = None, width: int = PlannerConfig.width,
                        batch: int = 100) -> dict:
    """The paper's metrics of a checkpoint on validation cases 0..val_cases-1, with the decision `evaluate`
    uses: the policy the checkpoint was trained as (``sg_dqn_nav.methods.make_policy``), its planner at depth
    ``depth`` (default: the method's) and width k for a Q method, the one-step lookahead for a value method."""
    data, sim = read_checkpoint(path)
    shipped = make_policy(checkpoint_policy(data), sim, model=path, planning_depth=depth, planning_width=width)
    policy = make_batch_policy(shipped.batch_decision, shipped.planning_actions)
    records = []
    for start in range(0, val_cases, batch):
        records += run_batched_episodes(policy, sim, "val", list(range(start, min(val_cases, start + batch))))
    metrics = compute_metrics(records, sim.time_limit, sim.time_step, GAMMA, sim.robot_v_pref)
    metrics["run_time_ms"] = float("nan")  # batched episodes: no per-decision time
    return metrics


def list_candidates(run_dir: str | Path) -> list[Candidate]:
    """Every ``ckpt_<episode>.pt`` of a training run with its training-time validation metrics."""
    out = []
    for path in sorted(Path(run_dir).glob("ckpt_*.pt")):
        m = _CKPT.search(path.name)
        if m is None:
            continue
        info = torch.load(path, map_location="cpu", weights_only=False).get("train_info", {})
        out.append(Candidate(path, int(info.get("episodes", m.group(1))), info.get("val", {})))
    if not out:
        seed_runs = sorted(p.name for p in Path(run_dir).glob("seed_*") if any(p.glob("ckpt_*.pt")))
        hint = f"; it is a `train --seeds` group: select one of its runs ({', '.join(seed_runs)})" if seed_runs else ""
        raise ValueError(f"{run_dir} holds no ckpt_<episode>.pt files (written by `sg-dqn-nav train`){hint}")
    return sorted(out, key=lambda c: c.episode)


def select_checkpoint(run_dir: str | Path, val_cases: int = 1000, top: int = 8,
                      min_episode: int = 0) -> tuple[Candidate, list[Candidate]]:
    """Re-validate the ``top`` checkpoints (by their 100-case (success, return)) of episode >=
    ``min_episode`` on ``val_cases`` cases; returns (winner, re-validated candidates in episode order)."""
    pool = [c for c in list_candidates(run_dir) if c.episode >= min_episode]
    if not pool:
        raise ValueError(f"{run_dir}: no checkpoint from episode {min_episode} on")
    ranked = sorted(pool, key=lambda c: (c.val100.get("success", 0.0), c.val100.get("avg_return", 0.0),
                                         c.episode), reverse=True)[:top]
    for c in ranked:
        c.val = validate_checkpoint(c.path, val_cases)
    winner = max(ranked, key=lambda c: (c.val["success"], c.val["avg_return"], c.episode))
    return winner, sorted(ranked, key=lambda c: c.episode)
