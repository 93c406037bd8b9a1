"""SG-DQN's networks (the dueling DQN's Q network too): graph attention encoder, dueling Q head, and the environment
model.

All inputs are in the planning frame of ``ModelConfig.input_frame``
(:func:`crowd_sim_node.frames.to_planning_frame`: the goal-aligned robot-centric frame by default, the world frame
for 'reference'), batched with padding: robot (B, 9), humans (B, N, 5), mask (B, N) bool (True = a real human).
N may be 0. Padded humans change nothing: they are masked out of every attention softmax.

Every module is seed-stackable (``sg_dqn_nav.common.layers``): with ``seeds=S`` the inputs lead with S too, robot
(S, B, 9), humans (S, B, N, 5), mask (S, B, N).
"""
from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

from crowd_sim_node.env import HUMAN_DIM, ROBOT_DIM
from crowd_sim_node.frames import N_ACTIONS, translated_no_rotation

from ...common.layers import ACTIVATIONS, NEG, Linear, matvec, mlp, seed_linear
from ...common.settings import Q_NETWORK_FORMS, check_choices

# The form switches (sg_dqn_nav.common.settings.Q_NETWORK_FORMS, the first choice the default):
# - activation (common.layers.ACTIVATIONS), of every MLP of the graph encoders, the attention FCN and the
#   environment model head; the dueling head uses ReLU in both.
# - attention_form: 'paper' (query/key projections, LeakyReLU(0.2) logits, h' = ReLU(sum alpha h)) or 'reference'
#   (the code's GraphAttentionLayer: an MLP 2E -> 64 -> 1 on [h_i || h_j], the activation after both layers,
#   h' = sum alpha h with no weight and no nonlinearity).
# - dueling_mean: the advantage mean subtracted per sample over the actions ('sample'), or over the whole batch and
#   all actions ('batch', the reference's ``DuelingDQN``: Q is then defined up to one constant per forward call,
#   which no comparison within a state sees).
# - env_model_output: the head predicts the change of each human's state ('residual', next = current + head) or
#   the next state itself ('absolute', the reference's ``StatePredictor``).
assert tuple(ACTIVATIONS) == Q_NETWORK_FORMS["activation"]
REFERENCE_ATTENTION_HIDDEN = 64
"""The reference attention MLP's hidden size (``graph_model.GraphAttentionLayer``: [64, 1])."""


@dataclass(frozen=True)
class ModelConfig:
    """Network sizes (paper §III-E; the reference code agrees)."""

    robot_hidden: int = 64
    """Psi_r: 9 -> robot_hidden -> embed."""
    human_hidden: int = 64
    """Psi_p: 5 -> human_hidden -> embed."""
    embed: int = 32
    """Node feature size of the graph (paper: 32)."""
    query_key: int = 32
    """Output size of the query/key projections Psi_q, Psi_k (paper: 32)."""
    attention_hidden: int = 0
    """Hidden size of the attention FCN on [q_i || k_j]; 0 = one linear layer, the original GAT's
    a^T [q_i || k_j] (default: 2x faster training; the reference code uses an MLP 64 -> 64 -> 1)."""
    gat_layers: int = 2
    """Graph attention layers; H = h0 + h1 + ... (paper: 2)."""
    dueling_hidden: int = 128
    """Trunk Psi_c 32 -> 128 -> 128, value 128 -> 128 -> 1, advantage 128 -> 128 -> 81 (paper/code)."""
    predictor_hidden: int = 64
    """Environment model head: embed -> 64 -> 5 per human (code: motion_predictor_dims [64, 5])."""
    n_actions: int = N_ACTIONS
    use_heading: bool = False
    """Feed the robot's heading (slot 8) to the networks. Off by default: a holonomic robot's heading
    does not change its motion, and in the simulator it is a constant pi/2 whose goal-frame value would
    leak the world direction of the goal (the reference code feeds it)."""
    input_frame: str = "goal"
    """``TrainConfig.input_frame``: 'goal' (inputs in the goal-aligned frame) or 'reference' (world-frame inputs; the
    Q network applies the reference code's ``trans_no_rotation``, the environment model takes them raw)."""
    activation: str = "relu"
    """'relu' (paper) or 'reference_leaky' (the code's LeakyReLU(-0.2)); see the form switches above."""
    attention_form: str = "paper"
    """'paper' or 'reference' (which ignores ``query_key`` and ``attention_hidden``)."""
    dueling_mean: str = "sample"
    """'sample' or 'batch'."""
    env_model_output: str = "residual"
    """'residual' or 'absolute'."""

    def __post_init__(self) -> None:
        check_choices(self, Q_NETWORK_FORMS)

    @classmethod
    def for_training(cls, train_cfg, use_heading: bool = False) -> "ModelConfig":
        """The networks a :class:`sg_dqn_nav.training.config.TrainConfig` trains (its input frame and form switches);
        ``use_heading`` for a robot whose actions depend on its heading (a unicycle)."""
        return cls(attention_hidden=train_cfg.attention_hidden, input_frame=train_cfg.input_frame,
                   use_heading=use_heading, **{name: getattr(train_cfg, name) for name in Q_NETWORK_FORMS})

    def to_dict(self) -> dict:
        return asdict(self)


class GraphAttentionLayer(nn.Module):
    """e_ij = LeakyReLU_0.2(a(q_i || k_j)), alpha = softmax_j over the neighbourhood, h' = ReLU(sum_j alpha_ij h_j)."""

    def __init__(self, embed: int, query_key: int, hidden: int, seeds: int | None = None) -> None:
        super().__init__()
        self.query = Linear(embed, query_key, seeds=seeds)
        self.key = Linear(embed, query_key, seeds=seeds)
        # The attention FCN's first layer acts on [q_i || k_j]; split into its q and k halves so that the
        # (M x M) pair tensor is formed by broadcasting instead of concatenation (same function, cheaper).
        # hidden == 0: a single linear layer (the original GAT's a^T [q_i || k_j]).
        self.hidden = hidden
        self.att_q = Linear(query_key, hidden or 1, seeds=seeds)
        self.att_k = Linear(query_key, hidden or 1, bias=False, seeds=seeds)
        self.att_out = Linear(hidden, 1, seeds=seeds) if hidden else None

    def forward(self, h: torch.Tensor, adjacency: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:param h: (B, M, E). :param adjacency: (B, M, M) bool, row i = who node i attends to.
        :return: (new h (B, M, E), attention (B, M, M)). (Seed stacks: a leading S on all three.)"""
        if self.att_out is None:
            # a^T [W_q h_i + b_q || W_k h_j] folded into two 1-row maps: the same function and the same
            # gradients as applying the layers one after the other, without the (B, M, 32) intermediates.
            w_q = self.att_q.weight @ self.query.weight  # (1, E)
            b_q = matvec(self.att_q.weight, self.query.bias) + self.att_q.bias  # (1,)
            w_k = self.att_k.weight @ self.key.weight
            b_k = matvec(self.att_k.weight, self.key.bias)
            q = seed_linear(h, w_q, b_q)  # (B, M, 1)
            k = seed_linear(h, w_k, b_k)
            logits = F.leaky_relu(q + k.transpose(-1, -2), 0.2)  # (B, M, 1) + (B, 1, M)
        else:
            q = self.att_q(self.query(h))  # (B, M, H)
            k = self.att_k(self.key(h))
            pair = F.relu(q[..., :, None, :] + k[..., None, :, :])  # (B, M, M, H)
            logits = F.leaky_relu(self.att_out(pair).squeeze(-1), 0.2)
        alpha = _masked_softmax(logits, adjacency)
        return F.relu(alpha @ h), alpha


def _masked_softmax(logits: torch.Tensor, adjacency: torch.Tensor) -> torch.Tensor:
    """Softmax of (..., M, M) logits over the neighbours j that ``adjacency`` allows (row i = node i's)."""
    logits = logits.masked_fill(~adjacency, NEG)
    # Softmax over neighbours written out: torch.softmax over a last dim of 6-11 is 3-4x slower on CPU.
    e = torch.exp(logits - logits.amax(dim=-1, keepdim=True))
    return e / e.sum(dim=-1, keepdim=True)


class ReferenceGraphAttentionLayer(nn.Module):
    """The reference code's attention layer (``ModelConfig.attention_form = 'reference'``): e_ij = MLP([h_i || h_j])
    (2E -> 64 -> 1, the activation after both layers), alpha = softmax_j over the neighbourhood, h' = sum_j alpha_ij
    h_j (no query/key projections, no weight matrix, no nonlinearity)."""

    def __init__(self, embed: int, activation: str, seeds: int | None = None) -> None:
        super().__init__()
        hidden = REFERENCE_ATTENTION_HIDDEN
        # The first layer on [h_i || h_j] split into its h_i and h_j halves: the (M x M) pair tensor is formed by
        # broadcasting, the same function as the concatenation.
        self.att_i = Linear(embed, hidden, seeds=seeds)
        self.att_j = Linear(embed, hidden, bias=False, seeds=seeds)
        self.att_out = Linear(hidden, 1, seeds=seeds)
        self.activation = ACTIVATIONS[activation]()

    def forward(self, h: torch.Tensor, adjacency: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """As :meth:`GraphAttentionLayer.forward`."""
        act = self.activation
        pair = act(self.att_i(h)[..., :, None, :] + self.att_j(h)[..., None, :, :])  # (B, M, M, 64)
        logits = act(self.att_out(pair)).squeeze(-1)
        alpha = _masked_softmax(logits, adjacency)
        return alpha @ h, alpha


@functools.lru_cache(maxsize=64)
def _full_adjacency(n: int) -> torch.Tensor:
    adj = torch.ones(1, n + 1, n + 1, dtype=torch.bool)
    adj[:, 1:, 0] = False
    return adj


def adjacency_matrix(mask: torch.Tensor) -> torch.Tensor:
    """(..., N) human mask -> (..., 1+N, 1+N) adjacency: the robot (node 0) attends to itself and every
    human; humans attend to every human (themselves included) but not to the invisible robot;
    nobody attends to padding. A padded row attends only to itself, which keeps its softmax finite."""
    *lead, N = mask.shape
    if bool(mask.all()):
        return _full_adjacency(N)[0].expand(*lead, N + 1, N + 1)
    valid = torch.cat([torch.ones(*lead, 1, dtype=torch.bool, device=mask.device), mask], dim=-1)
    adj = valid[..., None, :] & valid[..., :, None]
    adj[..., 1:, 0] = False
    eye = torch.eye(N + 1, dtype=torch.bool, device=mask.device)
    return adj | eye


class GraphEncoder(nn.Module):
    """Psi_r / Psi_p encoders and a stack of graph attention layers; returns H = h0 + h1 + h2."""

    def __init__(self, cfg: ModelConfig, seeds: int | None = None) -> None:
        super().__init__()
        self.use_heading = cfg.use_heading
        act = cfg.activation
        self.robot_encoder = mlp([ROBOT_DIM, cfg.robot_hidden, cfg.embed], last_relu=True, seeds=seeds, activation=act)
        self.human_encoder = mlp([HUMAN_DIM, cfg.human_hidden, cfg.embed], last_relu=True, seeds=seeds, activation=act)
        if cfg.attention_form == "reference":
            self.layers = nn.ModuleList(ReferenceGraphAttentionLayer(cfg.embed, act, seeds)
                                        for _ in range(cfg.gat_layers))
        else:
            self.layers = nn.ModuleList(GraphAttentionLayer(cfg.embed, cfg.query_key, cfg.attention_hidden, seeds)
                                        for _ in range(cfg.gat_layers))

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor
                ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """:return: (H (B, 1+N, E), [attention (B, 1+N, 1+N) per layer])."""
        if not self.use_heading:
            robot = torch.cat([robot[..., :8], torch.zeros_like(robot[..., 8:])], dim=-1)
        h = torch.cat([self.robot_encoder(robot)[..., None, :], self.human_encoder(humans)], dim=-2)
        adjacency = adjacency_matrix(mask)
        total, attentions = h, []
        for layer in self.layers:
            h, alpha = layer(h, adjacency)
            total = total + h
            attentions.append(alpha)
        return total, attentions


class DuelingQNetwork(nn.Module):
    """Q(s, .) for the 81 actions: graph encoder, robot row, dueling head (mean-centred per ``cfg.dueling_mean``)."""

    def __init__(self, cfg: ModelConfig | None = None, seeds: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ModelConfig()
        self.seeds = seeds
        d = cfg.dueling_hidden
        self.encoder = GraphEncoder(cfg, seeds)
        self.trunk = mlp([cfg.embed, d, d], last_relu=True, seeds=seeds)
        self.value = mlp([d, d, 1], last_relu=False, seeds=seeds)
        self.advantage = mlp([d, d, cfg.n_actions], last_relu=False, seeds=seeds)

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor,
                return_attention: bool = False):
        """:param robot: (B, 9) goal frame. :param humans: (B, N, 5). :param mask: (B, N) bool.
        :return: Q (B, 81) [, attention weights per layer (B, 1+N, 1+N)]."""
        if self.cfg.input_frame == "reference":
            robot, humans = translated_no_rotation(robot, humans)
        H, attentions = self.encoder(robot, humans, mask)
        z = self.trunk(H[..., 0, :])
        adv = self.advantage(z)
        if self.cfg.dueling_mean == "batch":
            # The reference's mean over the whole batch and all actions (per seed of a stack): one constant per call.
            centre = adv.mean(dim=tuple(range(1 if self.seeds is not None else 0, adv.dim())), keepdim=True)
        else:
            centre = adv.mean(dim=-1, keepdim=True)
        q = self.value(z) + adv - centre
        return (q, attentions) if return_attention else q


class EnvironmentModel(nn.Module):
    """Predicts every human's next observable state (px, py, vx, vy, radius) from the current state.

    Its own graph encoder (no weights shared with the Q network) and a per-human head
    embed -> 64 -> 5. Inputs and outputs are in the planning frame of the *current* step; by default the
    head predicts the change of each human's state (next = current + head: it starts from the constant-state
    guess); ``env_model_output = 'absolute'`` (the reference's form) predicts the next state itself, which the head
    must rebuild from the graph features.
    The robot is invisible to the humans, so the prediction does not depend on the robot's action.
    """

    def __init__(self, cfg: ModelConfig | None = None, seeds: int | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or ModelConfig()
        self.seeds = seeds
        self.encoder = GraphEncoder(cfg, seeds)
        self.head = mlp([cfg.embed, cfg.predictor_hidden, HUMAN_DIM], last_relu=False, seeds=seeds,
                         activation=cfg.activation)

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """:return: (B, N, 5) predicted next human states, goal frame of the current step."""
        H, _ = self.encoder(robot, humans, mask)
        out = self.head(H[..., 1:, :])
        return out if self.cfg.env_model_output == "absolute" else humans + out


