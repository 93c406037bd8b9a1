"""MP-RGL-Onestep (paper Tables I/II; baselines.md §2), as the SG-DQN authors trained it: a value V(s) with a
one-step lookahead over all 81 actions (``sg_dqn_nav.methods.value_lookahead``), the humans' next states from a
motion predictor trained jointly (the same MSE as SG-DQN's environment model; one prediction per state, shared by
the 81 candidates).

Two independent relational graphs (RGL: w_r 9 -> 64 -> 32, w_h 5 -> 64 -> 32, embedded-gaussian similarity
softmax(X W_a X^T) computed once, the value projection H_0 = w_v(X) 32 -> 32 of the SG-DQN code, 2 layers
H' = ReLU(A H W_l) + H); the value graph's robot row -> 32 -> 32 -> 100 -> 100 -> 1; the motion predictor's human
rows -> 32 -> 64 -> 5. Inputs: robot (..., 9), humans (..., N, 5), mask (..., N) bool.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from crowd_sim_node.frames import translated_no_rotation

from ..common.layers import masked_softmax, mlp
from .value_lookahead import ValueLearner, ValueMethod, ValueModelConfig, value_policy


def _seed_matmul(x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """x @ weight for a plain (E, F) weight, or seed s's (S, E, F)[s] applied to x[s] (S, ..., E) for a stack.

    A stack is one (S, rows, E) @ (S, E, F) product over all of a seed's rows. Broadcasting the weight over the
    batch instead (x @ weight[:, None, ...]) makes torch copy it once per state and multiply 11 x 32 blocks one
    by one: that was a third of an MP-RGL training's time (docs/results.md)."""
    if weight.dim() == 2:
        return x @ weight
    S = weight.shape[0]
    return torch.bmm(x.reshape(S, -1, x.shape[-1]), weight).reshape(*x.shape[:-1], weight.shape[-1])


class RGLGraph(nn.Module):
    """RGL's relational graph: X = [w_r(robot); w_h(humans)], A = softmax(X W_a X^T) over the real nodes
    (computed once), H = w_v(X) (``rgl_value_projection``; else X), then ``rgl_layers`` times
    H <- ReLU(A H W_l) + H. Returns H (..., 1 + N, E)."""

    def __init__(self, cfg: ValueModelConfig, seeds: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        E = cfg.rgl_embed
        self.w_r = mlp([9, cfg.rgl_hidden, E], last_relu=True, seeds=seeds)
        self.w_h = mlp([5, cfg.rgl_hidden, E], last_relu=True, seeds=seeds)
        lead = () if seeds is None else (seeds,)
        w_a = torch.empty(E, E)
        nn.init.orthogonal_(w_a)  # the code: randn, then orthogonal_
        self.w_a = nn.Parameter(w_a.expand(*lead, E, E).clone())
        self.w_v = mlp([E, E], last_relu=True, seeds=seeds) if cfg.rgl_value_projection else None
        # The code's layer weights are plain randn (E, E).
        self.w_layers = nn.ParameterList(nn.Parameter(torch.randn(E, E).expand(*lead, E, E).clone())
                                         for _ in range(cfg.rgl_layers))

    def similarity(self, robot: torch.Tensor, humans: torch.Tensor,
                   mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(X (..., 1 + N, E), A (..., 1 + N, 1 + N)): the node features and the similarity matrix."""
        if not self.cfg.use_heading:
            robot = torch.cat([robot[..., :8], torch.zeros_like(robot[..., 8:])], dim=-1)
        X = torch.cat([self.w_r(robot)[..., None, :], self.w_h(humans)], dim=-2)
        valid = torch.cat([mask.new_ones(*mask.shape[:-1], 1), mask], dim=-1)  # (..., 1 + N)
        logits = _seed_matmul(X, self.w_a) @ X.transpose(-1, -2)
        return X, masked_softmax(logits, valid[..., None, :].expand(logits.shape))

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        X, A = self.similarity(robot, humans, mask)
        H = X if self.w_v is None else self.w_v(X)
        for w in self.w_layers:
            H = torch.relu(_seed_matmul(A @ H, w)) + H
        return H


def translated_inputs(robot: torch.Tensor, humans: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The SG-DQN code's ``trans_no_rotation`` input from a goal-frame state (MP-RGL's value graph, option
    ``input_frame='translated'``).

    The code feeds robot [theta, theta, vx, vy, radius, d_goal, angle_to_goal, v_pref, theta] and humans
    [px - px_r, py - py_r, vx, vy, radius]: world axes, translated, not rotated; theta = pi/2 for its holonomic
    robot. A goal-frame state keeps the heading relative to the goal, h = theta - angle_to_goal (slot 8), so the
    same quantities follow by rotating through pi/2 - h into the frame whose y axis is the robot's heading. For
    our simulator's robot (theta = pi/2 always, ``SimConfig.robot_theta``) that frame is the world frame and the
    result is the code's input exactly; slots 0, 1 and 8 are the constant pi/2 (slot 8 is zeroed afterwards
    with ``use_heading`` off, a constant either way).

    :param robot: (..., 9) goal frame. :param humans: (..., N, 5) goal frame. :return: (robot', humans'), same shapes.
    """
    phi = math.pi / 2 - robot[..., 8]  # angle_to_goal in the heading-up frame
    c, s = torch.cos(phi), torch.sin(phi)

    def rot(x, y, c, s):  # goal frame -> heading-up frame: a rotation by +phi
        return x * c - y * s, x * s + y * c

    vx, vy = rot(robot[..., 2], robot[..., 3], c, s)
    up = torch.full_like(vx, math.pi / 2)
    goal_angle = torch.atan2(s, c)  # phi wrapped to (-pi, pi], as the code's atan2
    robot_t = torch.stack([up, up, vx, vy, robot[..., 4], robot[..., 5], goal_angle, robot[..., 7], up], -1)
    c, s = c[..., None], s[..., None]
    px, py = rot(humans[..., 0], humans[..., 1], c, s)
    hvx, hvy = rot(humans[..., 2], humans[..., 3], c, s)
    return robot_t, torch.stack([px, py, hvx, hvy, humans[..., 4]], -1)


class MPRGLValue(nn.Module):
    """V(s) of MP-RGL: the value graph's robot row through 32 -> 32 -> 100 -> 100 -> 1; (...).
    Inputs in the planning frame of ``cfg.input_frame``; the graph sees them as :meth:`graph_inputs` says."""

    def __init__(self, cfg: ValueModelConfig | None = None, seeds: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ValueModelConfig(policy="mp_rgl")
        self.seeds = seeds
        self.graph = RGLGraph(cfg, seeds)
        self.value = mlp([cfg.rgl_embed, *cfg.value_dims, 1], last_relu=False, seeds=seeds)

    def graph_inputs(self, robot: torch.Tensor, humans: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """What the value graph is fed: the goal-frame state itself ('goal'), :func:`translated_inputs` of it
        ('translated'), or the reference code's ``trans_no_rotation`` of the world-frame state ('reference')."""
        if self.cfg.input_frame == "translated":
            return translated_inputs(robot, humans)
        if self.cfg.input_frame == "reference":
            return translated_no_rotation(robot, humans)
        return robot, humans

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor,
                occupancy: torch.Tensor | None = None) -> torch.Tensor:
        robot, humans = self.graph_inputs(robot, humans)
        return self.value(self.graph(robot, humans, mask)[..., 0, :]).squeeze(-1)

    def robot_attention(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The robot's row of the value graph's similarity A over [self, humans...], (..., 1 + N)."""
        return self.graph.similarity(*self.graph_inputs(robot, humans), mask)[1][..., 0, :]


class MPRGLPredictor(nn.Module):
    """MP-RGL's motion predictor: the humans' next states (..., N, 5) in the goal frame of the current step,
    from its own relational graph (no weights shared with the value graph)."""

    def __init__(self, cfg: ValueModelConfig | None = None, seeds: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ValueModelConfig(policy="mp_rgl")
        self.seeds = seeds
        self.graph = RGLGraph(cfg, seeds)
        self.head = mlp([cfg.rgl_embed, cfg.predictor_hidden, 5], last_relu=False, seeds=seeds)

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        out = self.head(self.graph(robot, humans, mask)[..., 1:, :])
        return humans + out if self.cfg.predictor_residual else out


METHOD = ValueMethod("mp_rgl", MPRGLValue, predictor=MPRGLPredictor)


class Learner(ValueLearner):
    """MP-RGL-Onestep: V-learning and the motion predictor, lookahead through the predictor."""

    name = METHOD.name


def make_policy(cfg, model=None, planning_depth=None, planning_width=None, terminal_mask=None):
    """See ``value_lookahead.value_policy``."""
    return value_policy(METHOD, cfg, model, planning_depth, planning_width, terminal_mask)
