"""Exact counterfactual transitions (issue 41): the robot is invisible to the humans, so a stored transition
(s, a, s') also gives, for any other action a', the transition (s, a', s'_a') exactly: the robot moved by its
kinematics, the humans taken from the stored s', reward and done from the simulator's own reward function
(``crowd_sim_node.reward.compute_reward`` through :func:`sg_dqn_nav.common.successors.candidate_steps`, the step
the online planner takes with predicted humans). No model error and no extra simulation; the authors' follow-up,
SG-D3QN, trains on such transitions of the top 5 actions by Q.

What a state does not hold, a counterfactual cannot know: the simulated time (the step that times out is taken
as an ordinary one; with ``terminal_transitions`` off, the default, that step is never stored anyway).
"""
from __future__ import annotations

import torch

from crowd_sim_node.config import RewardConfig
from crowd_sim_node.kinematics import RobotKinematics

from .successors import candidate_steps


def counterfactual_batch(batch: dict[str, torch.Tensor], actions: torch.Tensor, action_table: torch.Tensor,
                         reward_cfg: RewardConfig, time_step: float, input_frame: str,
                         kinematics: RobotKinematics, keep_terminal: bool) -> dict[str, torch.Tensor]:
    """The transitions of ``actions`` from the states of a replay minibatch.

    :param batch: replay fields (every tensor (S, B, ...), planning frame of ``input_frame``): ``robot`` (9),
        ``humans`` (N, 5), ``mask`` (N), ``pred_target`` (the humans at t+1 in the frame of t, (N, 5)).
    :param actions: (S, B, K) action indices into ``action_table`` (81, 2), m/s in the planning frame (a
        unicycle's relative to its heading).
    :param keep_terminal: a transition that collides or reaches the goal counts (with ``done``) or is weighted 0
        (``TrainConfig.terminal_transitions``: the reference drops terminal transitions from its memory).
    :return: S x (B * K) transitions (each state's K candidates consecutive; their state is ``batch``'s, so that
        one Q forward of the B states serves all K): action, reward, done (float), next_robot, next_humans,
        next_mask, each (S, B * K, ...), and ``weight`` (S, B * K) float, 0 for the dropped terminal ones.
    """
    S, B, K = actions.shape
    robot = batch["robot"].reshape(S * B, -1)
    humans = batch["humans"].reshape(S * B, *batch["humans"].shape[2:])
    mask = batch["mask"].reshape(S * B, -1)
    velocities = kinematics.action_velocities(action_table[actions.reshape(S * B, K)], robot[:, None, :])
    reward, r2, h2, m2 = candidate_steps(robot, humans, mask, batch["pred_target"].reshape(humans.shape),
                                         velocities, reward_cfg, time_step, input_frame, kinematics)
    done = (reward.collision | reward.reached_goal).reshape(S, B * K)
    weight = torch.ones(S, B * K) if keep_terminal else (~done).float()
    return {
        "action": actions.reshape(S, B * K),
        "reward": reward.reward.reshape(S, B * K).float(),
        "done": done.float(),
        "next_robot": r2.reshape(S, B * K, -1),
        "next_humans": h2.reshape(S, B * K, *h2.shape[1:]),
        "next_mask": m2.reshape(S, B * K, -1),
        "weight": weight,
    }


def choose_actions(q: torch.Tensor, k: int, how: str, generators: list[torch.Generator] | None = None,
                   active: torch.Tensor | None = None) -> torch.Tensor:
    """K distinct actions per state, (S, B, K): the K best of ``q`` (S, B, A) ('top_q'), or K drawn without
    replacement, each seed from its own generator ('random'; a seed not in ``active`` (S,) bool draws nothing, so
    that it draws what it would alone, where it sits the update out); all A when k = A."""
    S, B, A = q.shape
    if k == A:
        return torch.arange(A).expand(S, B, A)
    if how == "top_q":
        return q.topk(k, dim=-1).indices
    if how == "random":
        return torch.stack([torch.rand(B, A, generator=g).argsort(dim=-1)[:, :k]
                            if active is None or bool(active[s]) else torch.zeros(B, k, dtype=torch.long)
                            for s, g in enumerate(generators)])
    raise ValueError(f"counterfactual choice must be 'top_q' or 'random', got {how!r}")
