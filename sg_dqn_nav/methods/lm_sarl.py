"""LM-SARL (paper Tables I/II; baselines.md §1), as the SG-DQN authors trained it: a value V(s) with a one-step
lookahead over all 81 actions (``sg_dqn_nav.methods.value_lookahead``), humans propagated at constant velocity.

V is the SARL network: per human the 13-d joint state of the goal frame plus a 4 x 4 x 3 local map of the *other*
humans (presence, mean vx, mean vy in a frame aligned with that human's velocity; 61 inputs), mlp1 61 -> 150 -> 100,
attention on [mlp1_i || mean_j mlp1_j] 200 -> 100 -> 100 -> 1 (masked softmax), mlp2 100 -> 100 -> 50, weighted sum,
mlp3 on [self state (6) || 50] 56 -> 150 -> 100 -> 100 -> 1. The local map's cells hold their channels at
``3 * cell + channel`` (CrowdNav); the SG-DQN code's ``2 * cell`` overwrote neighbouring cells (a bug we do not
copy). Inputs: robot (..., 9), humans (..., N, 5), mask (..., N) bool; padded humans are masked out of every
softmax, mean and map.
"""
from __future__ import annotations

import torch
from torch import nn

from crowd_sim_node.frames import to_goal_frame

from ..common.layers import masked_softmax, mlp
from .value_lookahead import ValueLearner, ValueMethod, ValueModelConfig, value_policy


def local_map(humans: torch.Tensor, mask: torch.Tensor, cell_num: int = 4, cell_size: float = 1.0) -> torch.Tensor:
    """Each human's local map of the other humans (LM-SARL's occupancy map with 3 channels).

    Around human i, in a frame whose x axis is human i's velocity direction (x axis of the input frame
    for a standing human), ``cell_num x cell_num`` cells of ``cell_size`` m centred on human i; a cell
    holds [1 if any other human is in it, mean vx, mean vy of those humans (rotated into that frame)].

    :param humans: (..., N, 5) [px, py, vx, vy, radius] in any common frame. :param mask: (..., N) bool.
    :return: (..., N, 3 * cell_num**2), cell c = cell_num * y_index + x_index at slots 3c, 3c+1, 3c+2.
    """
    pos, vel = humans[..., 0:2], humans[..., 2:4]
    angle = torch.atan2(vel[..., 1], vel[..., 0])[..., :, None]  # (..., N_i, 1)
    c, s = torch.cos(angle), torch.sin(angle)
    rel = pos[..., None, :, :] - pos[..., :, None, :]  # (..., N_i, N_j, 2): j relative to i
    x = rel[..., 0] * c + rel[..., 1] * s
    y = -rel[..., 0] * s + rel[..., 1] * c
    vx = vel[..., None, :, 0] * c + vel[..., None, :, 1] * s
    vy = -vel[..., None, :, 0] * s + vel[..., None, :, 1] * c
    ix = torch.floor(x / cell_size + cell_num / 2)
    iy = torch.floor(y / cell_size + cell_num / 2)
    n = humans.shape[-2]
    inside = (ix >= 0) & (ix < cell_num) & (iy >= 0) & (iy < cell_num)
    others = ~torch.eye(n, dtype=torch.bool, device=humans.device)
    valid = inside & others & mask[..., None, :] & mask[..., :, None]
    cell = torch.where(valid, iy * cell_num + ix, torch.full_like(ix, -1.0)).long()
    onehot = (cell[..., None] == torch.arange(cell_num * cell_num, device=humans.device)).to(humans.dtype)
    count = onehot.sum(-2)  # (..., N_i, cells)
    mean_vx = (onehot * vx[..., None]).sum(-2) / count.clamp(min=1.0)
    mean_vy = (onehot * vy[..., None]).sum(-2) / count.clamp(min=1.0)
    presence = (count > 0).to(humans.dtype)
    return torch.stack([presence, mean_vx, mean_vy], dim=-1).flatten(-2)


def robot_self_state(robot: torch.Tensor, use_heading: bool) -> torch.Tensor:
    """The 6-d self state of the goal frame: [d_goal, v_pref, theta, radius, vx, vy], (..., 6)."""
    theta = robot[..., 8] if use_heading else torch.zeros_like(robot[..., 8])
    return torch.stack([robot[..., 5], robot[..., 7], theta, robot[..., 4], robot[..., 2], robot[..., 3]], -1)


def joint_state(robot: torch.Tensor, humans: torch.Tensor, use_heading: bool) -> torch.Tensor:
    """CrowdNav's 13-d rotated joint state per human: [self (6), px, py, vx, vy, r_i, d_i, r + r_i], (..., N, 13)."""
    own = robot_self_state(robot, use_heading)[..., None, :].expand(*humans.shape[:-1], 6)
    dist = torch.linalg.vector_norm(humans[..., 0:2], dim=-1, keepdim=True)
    radius_sum = robot[..., None, 4:5] + humans[..., 4:5]
    return torch.cat([own, humans[..., 0:5], dist, radius_sum], dim=-1)


class LMSARLValue(nn.Module):
    """V(s) of LM-SARL: (robot (..., 9), humans (..., N, 5), mask (..., N)) -> (...)."""

    def __init__(self, cfg: ValueModelConfig | None = None, seeds: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ValueModelConfig(policy="lm_sarl")
        self.seeds = seeds
        in_dim = 13 + 3 * cfg.cell_num ** 2
        self.mlp1 = mlp([in_dim, *cfg.mlp1], last_relu=True, seeds=seeds)
        self.mlp2 = mlp([cfg.mlp1[-1], *cfg.mlp2], last_relu=False, seeds=seeds)
        self.attention = mlp([2 * cfg.mlp1[-1], *cfg.attention, 1], last_relu=False, seeds=seeds)
        self.mlp3 = mlp([6 + cfg.mlp2[-1], *cfg.mlp3, 1], last_relu=False, seeds=seeds)

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor,
                occupancy: torch.Tensor | None = None, return_attention: bool = False):
        """:param occupancy: the humans' :func:`local_map` if already known, (..., N, 48); it depends only on
        the humans, not on the robot, so the lookahead computes it once for all 81 candidates."""
        cfg = self.cfg
        if cfg.input_frame == "reference":  # world-frame states: rotated into the goal frame, as cadrl.py's rotate
            robot, humans = to_goal_frame(robot, humans)
        if occupancy is None:
            occupancy = local_map(humans, mask, cfg.cell_num, cfg.cell_size)
        own = robot_self_state(robot, cfg.use_heading)
        if humans.shape[-2] == 0:
            weights = humans.new_zeros(humans.shape[:-1])
            pooled = robot.new_zeros(*robot.shape[:-1], cfg.mlp2[-1])
        else:
            h1 = self.mlp1(torch.cat([joint_state(robot, humans, cfg.use_heading), occupancy], dim=-1))
            m = mask[..., None].to(h1.dtype)
            mean = (h1 * m).sum(-2, keepdim=True) / m.sum(-2, keepdim=True).clamp(min=1.0)
            scores = self.attention(torch.cat([h1, mean.expand_as(h1)], dim=-1)).squeeze(-1)
            weights = masked_softmax(scores, mask)
            pooled = (weights[..., None] * self.mlp2(h1)).sum(-2)
        value = self.mlp3(torch.cat([own, pooled], dim=-1)).squeeze(-1)
        return (value, weights) if return_attention else value


    def robot_attention(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The attention over [self, humans...] (self = 0: SARL pools the humans only), (..., 1 + N)."""
        _, w = self(robot, humans, mask, return_attention=True)
        return torch.cat([w.new_zeros(*w.shape[:-1], 1), w], dim=-1)


def configured_local_map(humans: torch.Tensor, mask: torch.Tensor, cfg: ValueModelConfig) -> torch.Tensor:
    """:func:`local_map` with the config's cells: it depends only on the humans (rotation and translation invariant),
    so the lookahead computes it once per state for all 81 candidates."""
    return local_map(humans, mask, cfg.cell_num, cfg.cell_size)


METHOD = ValueMethod("lm_sarl", LMSARLValue, predictor=None, human_features=configured_local_map)


class Learner(ValueLearner):
    """LM-SARL: V-learning, constant-velocity lookahead."""

    name = METHOD.name


def make_policy(cfg, model=None, planning_depth=None, planning_width=None, terminal_mask=None):
    """See ``value_lookahead.value_policy``."""
    return value_policy(METHOD, cfg, model, planning_depth, planning_width, terminal_mask)
