"""The paper's value-network baselines: LM-SARL and MP-RGL-Onestep, as the SG-DQN authors trained them.

Both learn a state value V(s) (not Q) and decide by a **one-step lookahead over all 81 actions**::

    a* = argmax_a  r(s, a) + gamma_bar * V(s'_a)

where the robot's successor comes from exact holonomic kinematics, the humans' from a prediction that is
the same for every action (the robot is invisible to them), and r from the simulator's own reward
function (``crowd_sim_node.reward.compute_reward``, the x10 reward the planner of SG-DQN uses too).

- **LM-SARL** (``lm_sarl``, baselines.md §1): humans propagated at constant velocity; V from the SARL
  network: per human the 13-d joint state of the goal frame plus a 4 x 4 x 3 local map of the *other*
  humans (presence, mean vx, mean vy in a frame aligned with that human's velocity; 61 inputs), mlp1
  61 -> 150 -> 100, attention on [mlp1_i || mean_j mlp1_j] 200 -> 100 -> 100 -> 1 (masked softmax),
  mlp2 100 -> 100 -> 50, weighted sum, mlp3 on [self state (6) || 50] 56 -> 150 -> 100 -> 100 -> 1.
  The local map's cells hold their channels at ``3 * cell + channel`` (CrowdNav); the SG-DQN code's
  ``2 * cell`` overwrote neighbouring cells (a bug we do not copy).
- **MP-RGL-Onestep** (``mp_rgl``, baselines.md §2): two independent relational graphs (RGL: w_r 9 -> 64 -> 32,
  w_h 5 -> 64 -> 32, embedded-gaussian similarity softmax(X W_a X^T) computed once, the value projection
  H_0 = w_v(X) 32 -> 32 of the SG-DQN code, 2 layers H' = ReLU(A H W_l) + H); the value graph's robot row
  -> 32 -> 32 -> 100 -> 100 -> 1; the motion predictor's human rows -> 32 -> 64 -> 5, predicting the humans'
  next states (trained with the same MSE as SG-DQN's environment model). One human prediction per state, shared
  by the 81 candidates.

Training (``sg_dqn_nav.train``, the one loop of every learned policy): RL only, SG-DQN's schedule and reward,
TD(0) y = r + gamma_bar (1 - done) V_target(s'), MSE, Adam 5e-4, target copy every 500 episodes; for MP-RGL the
predictor's loss is added (one Adam step for both). Every network here is seed-stackable like SG-DQN's
(``sg_dqn_nav.model``): ``seeds=S`` holds S independent parameter sets.

Inputs are the goal-aligned frame of ``crowd_sim_node.frames`` (robot (..., 9), humans (..., N, 5), mask
(..., N) bool); padded humans are masked out of every softmax, mean and reward.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import torch
from torch import nn

from crowd_sim_node.config import RewardConfig, SimConfig
from crowd_sim_node.frames import action_table, to_goal_frame, to_planning_frame, translated_no_rotation

from .learners import SeedAdam, _SeedsFlattened, model_loss
from .model import _NEG, _mlp, stack_seeds, unstack_seed
from .names import VALUE_POLICIES
from .planner import candidate_steps
from .settings import check_input_frame, upgrade_settings
from .sgdqn import TracedDecisionPolicy, _TracedBuckets, checkpoint_header, checkpoint_policy, read_checkpoint


# ---------------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ValueModelConfig:
    """Network sizes of the value baselines (baselines.md §1, §2; the reference configs agree)."""

    policy: str = "lm_sarl"
    """'lm_sarl' or 'mp_rgl'."""
    use_heading: bool = False
    """Feed the robot's heading; off as for SG-DQN (docs/design.md, 'heading feature')."""
    # LM-SARL
    cell_num: int = 4
    """Local map: cell_num x cell_num cells around each human (code: 4)."""
    cell_size: float = 1.0
    """Local map cell edge, m (code: 1)."""
    mlp1: tuple[int, ...] = (150, 100)
    mlp2: tuple[int, ...] = (100, 50)
    attention: tuple[int, ...] = (100, 100)
    mlp3: tuple[int, ...] = (150, 100, 100)
    # MP-RGL
    rgl_hidden: int = 64
    """w_r / w_h: input -> rgl_hidden -> rgl_embed (code: [64, 32])."""
    rgl_embed: int = 32
    """Node features X (code: gcn.X_dim 32)."""
    rgl_layers: int = 2
    rgl_value_projection: bool = True
    """Propagate H_0 = w_v(X) (one 32 -> 32 ReLU layer) instead of X itself; the similarity A stays computed from
    X. The SG-DQN code of the paper's release (@29957a2 ``graph_model.RGL``, added 2021-01-11) has it; the RGL code
    the baseline was first built on (@0435b5f) and RGL's own do not. Checkpoints written before this option
    existed were trained without it and load so."""
    value_dims: tuple[int, ...] = (32, 100, 100)
    """Value head on the robot row: rgl_embed -> 32 -> 100 -> 100 -> 1 (code: value_network_dims)."""
    predictor_hidden: int = 64
    """Motion predictor head: rgl_embed -> 64 -> 5 per human (code: motion_predictor_dims)."""
    predictor_residual: bool = True
    """Predict next = current + head (as our SG-DQN environment model; the code predicts the next state
    directly, the same function class)."""
    input_frame: str = "goal"
    """``TrainConfig.input_frame``: 'goal' (every network on the goal-aligned frame, actions relative to the goal),
    'reference' (world-frame states and actions fixed in the episode frame; MP-RGL's value graph fed the reference
    code's ``trans_no_rotation``, its predictor the raw state, LM-SARL's value the goal rotation as ``cadrl.py``) or,
    MP-RGL only, 'translated' (the earlier diagnostic: goal-frame states and actions, the value graph fed
    :func:`translated_inputs`, the predictor the goal frame)."""

    def __post_init__(self) -> None:
        if self.policy not in VALUE_POLICIES:
            raise ValueError(f"ValueModelConfig.policy must be one of {VALUE_POLICIES}, got {self.policy!r}")
        check_input_frame(self.policy, self.input_frame)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ValueModelConfig":
        known = {f.name: f for f in fields(cls)}
        data = upgrade_settings(data)  # value_input_frame: input_frame's old name
        unknown = set(data) - set(known)
        if unknown:
            raise ValueError(f"unknown value-model settings {sorted(unknown)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


# ---------------------------------------------------------------------------------------------------
# LM-SARL
# ---------------------------------------------------------------------------------------------------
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


def _masked_softmax(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Softmax over the last dim with masked entries exactly 0 (an all-masked row gives all zeros)."""
    logits = logits.masked_fill(~mask, _NEG)
    e = torch.exp(logits - logits.amax(dim=-1, keepdim=True)) * mask
    return e / e.sum(dim=-1, keepdim=True).clamp(min=1e-30)


class LMSARLValue(nn.Module):
    """V(s) of LM-SARL: (robot (..., 9), humans (..., N, 5), mask (..., N)) -> (...)."""

    def __init__(self, cfg: ValueModelConfig | None = None, seeds: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ValueModelConfig(policy="lm_sarl")
        self.seeds = seeds
        in_dim = 13 + 3 * cfg.cell_num ** 2
        self.mlp1 = _mlp([in_dim, *cfg.mlp1], last_relu=True, seeds=seeds)
        self.mlp2 = _mlp([cfg.mlp1[-1], *cfg.mlp2], last_relu=False, seeds=seeds)
        self.attention = _mlp([2 * cfg.mlp1[-1], *cfg.attention, 1], last_relu=False, seeds=seeds)
        self.mlp3 = _mlp([6 + cfg.mlp2[-1], *cfg.mlp3, 1], last_relu=False, seeds=seeds)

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
            weights = _masked_softmax(scores, mask)
            pooled = (weights[..., None] * self.mlp2(h1)).sum(-2)
        value = self.mlp3(torch.cat([own, pooled], dim=-1)).squeeze(-1)
        return (value, weights) if return_attention else value


# ---------------------------------------------------------------------------------------------------
# MP-RGL-Onestep
# ---------------------------------------------------------------------------------------------------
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
        self.w_r = _mlp([9, cfg.rgl_hidden, E], last_relu=True, seeds=seeds)
        self.w_h = _mlp([5, cfg.rgl_hidden, E], last_relu=True, seeds=seeds)
        lead = () if seeds is None else (seeds,)
        w_a = torch.empty(E, E)
        nn.init.orthogonal_(w_a)  # the code: randn, then orthogonal_
        self.w_a = nn.Parameter(w_a.expand(*lead, E, E).clone())
        self.w_v = _mlp([E, E], last_relu=True, seeds=seeds) if cfg.rgl_value_projection else None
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
        return X, _masked_softmax(logits, valid[..., None, :].expand(logits.shape))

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
        self.value = _mlp([cfg.rgl_embed, *cfg.value_dims, 1], last_relu=False, seeds=seeds)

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


class MPRGLPredictor(nn.Module):
    """MP-RGL's motion predictor: the humans' next states (..., N, 5) in the goal frame of the current step,
    from its own relational graph (no weights shared with the value graph)."""

    def __init__(self, cfg: ValueModelConfig | None = None, seeds: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ValueModelConfig(policy="mp_rgl")
        self.seeds = seeds
        self.graph = RGLGraph(cfg, seeds)
        self.head = _mlp([cfg.rgl_embed, cfg.predictor_hidden, 5], last_relu=False, seeds=seeds)

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        out = self.head(self.graph(robot, humans, mask)[..., 1:, :])
        return humans + out if self.cfg.predictor_residual else out


def value_network(cfg: ValueModelConfig, seeds: int | None = None) -> nn.Module:
    return (LMSARLValue if cfg.policy == "lm_sarl" else MPRGLValue)(cfg, seeds)


def constant_velocity(humans: torch.Tensor, time_step: float) -> torch.Tensor:
    """The humans one step later at constant velocity (LM-SARL's propagation), (..., N, 5)."""
    nxt = humans.clone()
    nxt[..., 0:2] = humans[..., 0:2] + humans[..., 2:4] * time_step
    return nxt


# ---------------------------------------------------------------------------------------------------
# The one-step lookahead
# ---------------------------------------------------------------------------------------------------
class OneStepLookahead:
    """argmax_a r(s, a) + gamma_bar * V(s'_a) over every action, batched over states and actions.

    :param value_net: V on planning-frame states (B, 9), (B, N, 5), (B, N) -> (B,) (the goal frame, or the world
        for ``input_frame='reference'``).
    :param predictor: the humans' next states (B, N, 5) in the planning frame of s, or None for constant velocity.
    :param terminal_mask: zero V(s'_a) after a predicted collision or arrival. Default False: the reference
        code's lookahead adds gamma_bar * V(s') whatever r says (docs/design.md).
    """

    def __init__(self, value_net, predictor, actions: torch.Tensor, reward: RewardConfig, discount: float,
                 time_step: float, terminal_mask: bool = False, local_map_cfg: tuple[int, float] | None = None,
                 input_frame: str = "goal") -> None:
        self.value_net, self.predictor = value_net, predictor
        self.input_frame = input_frame
        """States and actions are in the planning frame of this input frame (``crowd_sim_node.frames``)."""
        self.actions, self.reward = actions, reward
        self.discount, self.time_step, self.terminal_mask = discount, time_step, terminal_mask
        self.local_map_cfg = local_map_cfg
        """(cell_num, cell_size) when V takes a precomputed local map (LM-SARL): computed once per state."""

    def action_values(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """r(s, a) + gamma_bar V(s'_a) for every state and action, (B, 81)."""
        B, N = mask.shape
        A = self.actions.shape[0]
        dt = self.time_step
        if self.predictor is None:
            next_humans = constant_velocity(humans, dt)
        else:
            next_humans = self.predictor(robot, humans, mask)
        reward, r2, h2, m2 = candidate_steps(robot, humans, mask, next_humans, self.actions[None].expand(B, A, 2),
                                             self.reward, dt, self.input_frame)
        if self.local_map_cfg is not None:
            # The local map is rotation and translation invariant: one per state serves all its candidates.
            occupancy = local_map(next_humans, mask, *self.local_map_cfg)
            occupancy = occupancy.repeat_interleave(A, dim=0)
            value = self.value_net(r2, h2, m2, occupancy).reshape(B, A)
        else:
            value = self.value_net(r2, h2, m2).reshape(B, A)
        if self.terminal_mask:
            value = torch.where(reward.collision | reward.reached_goal, torch.zeros_like(value), value)
        return reward.reward + self.discount * value

    @torch.no_grad()
    def plan(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """:return: (B,) chosen action indices."""
        return self.action_values(robot, humans, mask).argmax(dim=1)


# ---------------------------------------------------------------------------------------------------
# Checkpoints
# ---------------------------------------------------------------------------------------------------
@dataclass
class ValueCheckpoint:
    policy: str
    value_net: nn.Module
    predictor: nn.Module | None
    sim_config: SimConfig
    model_config: ValueModelConfig
    meta: dict = field(default_factory=dict)


def save_value_checkpoint(path: str | Path, value_net: nn.Module, predictor: nn.Module | None,
                          sim_config: SimConfig, train_info: dict | None = None) -> Path:
    """One self-describing file like SG-DQN's (``sg_dqn_nav.sgdqn.save_checkpoint``), with ``policy`` naming
    the baseline and its value network (and predictor) instead of Q and the environment model."""
    cfg: ValueModelConfig = value_net.cfg
    payload = {
        **checkpoint_header(sim_config, cfg.input_frame),
        "policy": cfg.policy,
        "model_config": cfg.to_dict(),
        "value_net": {k: v.detach().clone() for k, v in value_net.state_dict().items()},
        "predictor": None if predictor is None else {k: v.detach().clone() for k, v in predictor.state_dict().items()},
        "train_info": dict(train_info or {}, policy=cfg.policy),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def load_value_checkpoint(path: str | Path, expect_scenario: str | None = None,
                          expect_policy: str | None = None) -> ValueCheckpoint:
    """Load an LM-SARL / MP-RGL checkpoint; a ValueError says why one does not fit (another policy's file,
    another scenario, other sizes)."""
    data, sim_cfg = read_checkpoint(path, expect_scenario)
    policy = checkpoint_policy(data)
    if policy not in VALUE_POLICIES:
        raise ValueError(f"{path} was trained as {policy!r}, not as a value baseline {VALUE_POLICIES}: "
                         f"use --policy {policy}")
    if expect_policy is not None and policy != expect_policy:
        raise ValueError(f"{path} was trained as {policy!r}, not {expect_policy!r}: use --policy {policy}")
    # A checkpoint from before the value projection was an option was trained without it.
    cfg = ValueModelConfig.from_dict({"rgl_value_projection": False, **data["model_config"]})
    value_net = value_network(cfg)
    predictor = MPRGLPredictor(cfg) if policy == "mp_rgl" else None
    try:
        value_net.load_state_dict(data["value_net"])
        if predictor is not None:
            predictor.load_state_dict(data["predictor"])
    except (RuntimeError, TypeError, KeyError) as exc:
        raise ValueError(f"{path}: weights do not fit the {policy} network sizes {cfg}: {exc}") from exc
    value_net.eval()
    if predictor is not None:
        predictor.eval()
    meta = {k: v for k, v in data.items() if k not in ("value_net", "predictor")}
    return ValueCheckpoint(policy, value_net, predictor, sim_cfg, cfg, meta)


# ---------------------------------------------------------------------------------------------------
# The policy (evaluate, select, the planner node)
# ---------------------------------------------------------------------------------------------------
def make_lookahead(value_net: nn.Module, predictor: nn.Module | None, sim: SimConfig, cfg: ValueModelConfig,
                   terminal_mask: bool = False) -> OneStepLookahead:
    """The lookahead the baseline decides with (training, validation, evaluation alike)."""
    actions = torch.as_tensor(action_table(sim.robot_v_pref), dtype=torch.float32)
    return OneStepLookahead(value_net, predictor, actions, sim.reward,
                            discount=sim.step_discount(), time_step=sim.time_step,
                            terminal_mask=terminal_mask,
                            local_map_cfg=(cfg.cell_num, cfg.cell_size) if cfg.policy == "lm_sarl" else None,
                            input_frame=cfg.input_frame)


class _WorldFrameLookahead(nn.Module):
    """World-frame state (1, 9), (1, N, 5), mask (1, N) -> chosen action (1,): the frame transform and the whole
    lookahead as one module, traced per crowd-size bucket like SG-DQN's decision (``sgdqn._TracedBuckets``)."""

    def __init__(self, lookahead: OneStepLookahead) -> None:
        super().__init__()
        self.value_net, self.predictor = lookahead.value_net, lookahead.predictor  # parameters, not constants
        self.lookahead = lookahead

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        rg, hg = to_planning_frame(robot, humans, self.lookahead.input_frame)
        return self.lookahead.action_values(rg, hg, mask).argmax(dim=1)


class ValueLookaheadPolicy(TracedDecisionPolicy):
    """LM-SARL or MP-RGL-Onestep on a trained checkpoint: world-frame state in, world-frame velocity out.

    ``predict`` runs a TorchScript trace of the whole decision per crowd-size bucket (5, 10, 20, 50; padded
    humans are masked out of every softmax, mean, map and reward), as SG-DQN's does; ``warm_up`` builds them."""

    def __init__(self, checkpoint: ValueCheckpoint, name: str | None = None, terminal_mask: bool = False) -> None:
        self.checkpoint = checkpoint
        self.lookahead = make_lookahead(checkpoint.value_net, checkpoint.predictor, checkpoint.sim_config,
                                        checkpoint.model_config, terminal_mask)
        self._plan_world = _TracedBuckets(_WorldFrameLookahead(self.lookahead))
        self.input_frame = checkpoint.model_config.input_frame
        self.planning_actions = self.lookahead.actions
        self._actions_float64 = self.planning_actions.double().numpy()
        self.name = name or checkpoint.policy
        self.last_action: int | None = None

    @classmethod
    def from_file(cls, path: str | Path, expect_scenario: str | None = None,
                  expect_policy: str | None = None, terminal_mask: bool = False) -> "ValueLookaheadPolicy":
        return cls(load_value_checkpoint(path, expect_scenario, expect_policy), terminal_mask=terminal_mask)

    @torch.no_grad()
    def attention(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        """LM-SARL's attention over [self, humans...] (self = 0), (1 + N,); MP-RGL: the robot row of A."""
        rg, hg, mask = self._planning_frame_batch(robot, humans)
        net = self.checkpoint.value_net
        if isinstance(net, LMSARLValue):
            _, w = net(rg, hg, mask, return_attention=True)
            return np.concatenate([[0.0], w[0].numpy()])
        return net.graph.similarity(*net.graph_inputs(rg, hg), mask)[1][0, 0].numpy()


# ---------------------------------------------------------------------------------------------------
# The learner (what sg_dqn_nav.train trains)
# ---------------------------------------------------------------------------------------------------
class ValueLearner:
    """V-learning with a target network for S seeds; greedy = the one-step lookahead (MP-RGL: with the
    jointly trained motion predictor). The interface of ``sg_dqn_nav.learners.QLearner``."""

    name = "lm_sarl"
    target_width = 1
    """The replay memory caches V_target(s') (one number per transition)."""

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int]) -> None:
        self.cfg, self.sim_cfg = train_cfg, sim_cfg
        self.seed_list = list(seeds)
        S = self.seeds = len(seeds)
        self.model_cfg = ValueModelConfig(policy=self.name, input_frame=train_cfg.input_frame)
        self.step_discount = sim_cfg.step_discount(train_cfg.gamma)
        self.uses_predictor = self.name == "mp_rgl"
        values, predictors = [], []
        for seed in seeds:
            torch.manual_seed(seed)  # per seed: the initialisation a one-seed run of that seed gets
            values.append(value_network(self.model_cfg))
            if self.uses_predictor:
                predictors.append(MPRGLPredictor(self.model_cfg))
        self.value_net = stack_seeds(values)
        self.target_net = stack_seeds(values)
        self.target_net.requires_grad_(False)
        self.predictor = stack_seeds(predictors) if self.uses_predictor else None
        trained = [self.value_net] + ([self.predictor] if self.uses_predictor else [])
        self.optimizer = SeedAdam(trained, S, train_cfg.learning_rate)
        self.lookahead = make_lookahead(_SeedsFlattened(self.value_net, S),
                                        None if self.predictor is None else _SeedsFlattened(self.predictor, S),
                                        sim_cfg, self.model_cfg)
        self.planning_actions = self.lookahead.actions
        self.input_frame = train_cfg.input_frame

    def _networks(self) -> list[nn.Module]:
        return [self.value_net] + ([self.predictor] if self.predictor is not None else [])

    def eval_mode(self, evaluating: bool) -> None:
        for net in self._networks():
            net.train(not evaluating)

    @torch.no_grad()
    def greedy(self, robot: torch.Tensor, humans: torch.Tensor) -> torch.Tensor:
        """Greedy actions for planning-frame states robot (S, X, 9), humans (S, X, N, 5): (S, X) indices."""
        S, X = robot.shape[:2]
        mask = torch.ones(S * X, humans.shape[2], dtype=torch.bool)
        actions = self.lookahead.plan(robot.reshape(S * X, -1), humans.reshape(S * X, *humans.shape[2:]), mask)
        return actions.reshape(S, X)

    def update(self, batch: dict[str, torch.Tensor], active: torch.Tensor) -> torch.Tensor:
        """One minibatch step for the active seeds; returns the losses (S, 2): TD, predictor (NaN if none)."""
        v = self.value_net(batch["robot"], batch["humans"], batch["mask"])  # (S, B)
        target = batch["reward"] + self.step_discount * (1.0 - batch["done"]) * batch["next_target_q"][..., 0]
        v_loss = ((target - v) ** 2).mean(dim=-1)
        total = v_loss
        if self.predictor is not None:
            p_loss = model_loss(self.predictor, batch)
            total = total + p_loss
        else:
            p_loss = torch.full_like(v_loss, math.nan)
        self.optimizer.minimize(total, active)
        return torch.stack([v_loss.detach(), p_loss.detach()], dim=1)

    @torch.no_grad()
    def target_values(self, next_robot: torch.Tensor, next_humans: torch.Tensor,
                      next_mask: torch.Tensor) -> torch.Tensor:
        """V_target(s') for (S, X) successor states: (S, X, 1), what the replay memory caches."""
        return self.target_net(next_robot, next_humans, next_mask)[..., None]

    def copy_target(self) -> None:
        self.target_net.load_state_dict(self.value_net.state_dict())

    def save_seed_checkpoint(self, s: int, path: Path, sim_cfg: SimConfig, info: dict) -> Path:
        value = value_network(self.model_cfg)
        value.load_state_dict(unstack_seed(self.value_net, s))
        predictor = None
        if self.predictor is not None:
            predictor = MPRGLPredictor(self.model_cfg)
            predictor.load_state_dict(unstack_seed(self.predictor, s))
        return save_value_checkpoint(path, value.eval(), None if predictor is None else predictor.eval(), sim_cfg, info)

    def seed_state(self, s: int) -> dict:
        state = {"value_net": unstack_seed(self.value_net, s), "target_net": unstack_seed(self.target_net, s),
                 "optimizer": self.optimizer.seed_state(s)}
        if self.predictor is not None:
            state["predictor"] = unstack_seed(self.predictor, s)
        return state

    @torch.no_grad()
    def load_seed_state(self, s: int, state: dict) -> None:
        names = ["value_net", "target_net"] + (["predictor"] if self.predictor is not None else [])
        for name in names:
            own = getattr(self, name).state_dict()
            for key, value in state[name].items():
                own[key][s].copy_(value)  # in place: the parameters stay views of the optimizer's buffer
        self.optimizer.load_seed_state(s, state["optimizer"])


class LMSARLLearner(ValueLearner):
    """LM-SARL: V-learning, constant-velocity lookahead."""

    name = "lm_sarl"


class MPRGLLearner(ValueLearner):
    """MP-RGL-Onestep: V-learning and the motion predictor, lookahead through the predictor."""

    name = "mp_rgl"
