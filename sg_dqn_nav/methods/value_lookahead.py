"""What the value methods (LM-SARL, MP-RGL-Onestep; ``sg_dqn_nav.methods.lm_sarl`` / ``mp_rgl``) share: their network
config, the one-step lookahead they decide with, their checkpoint, their policy object and their learner.

Both learn a state value V(s) (not Q) and decide by a **one-step lookahead over all 81 actions**::

    a* = argmax_a  r(s, a) + gamma_bar * V(s'_a)

where the robot's successor comes from exact holonomic kinematics, the humans' from a prediction that is the same
for every action (the robot is invisible to them: a method's predictor, or constant velocity), and r from the
simulator's own reward function (``crowd_sim_node.reward.compute_reward``, the x10 reward SG-DQN's planner uses too).

Training (``sg_dqn_nav.training.train``, the one loop of every learned method): RL only, SG-DQN's schedule and
reward, TD(0) y = r + gamma_bar (1 - done) V_target(s'), MSE, Adam 5e-4, target copy every 500 episodes; a
predictor's loss is added (one Adam step for both). Every network is seed-stackable (``sg_dqn_nav.common.layers``).

Inputs are in the planning frame of the config's ``input_frame`` (robot (..., 9), humans (..., N, 5), mask (..., N)
bool); padded humans are masked out of every softmax, mean and reward.
"""
from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from crowd_sim_node.config import RewardConfig, SimConfig
from crowd_sim_node.frames import sim_action_table, to_planning_frame
from crowd_sim_node.kinematics import HOLONOMIC, RobotKinematics

from ..common.checkpoint import (checkpoint_header, checkpoint_policy, read_checkpoint, shipped_model, weights,
                                 write_checkpoint)
from ..common.decision import TracedBuckets, TracedDecisionPolicy
from ..common.layers import stack_seeds, unstack_seed
from ..common.learner import SeedStackLearner, model_loss
from ..common.optim import SeedAdam, SeedsFlattened
from ..common.registry import VALUE_POLICIES
from ..common.settings import PlannerConfig, check_input_frame, upgrade_settings
from ..common.successors import candidate_steps
from . import method_module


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
    ``mp_rgl.translated_inputs``, the predictor the goal frame)."""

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


def constant_velocity(humans: torch.Tensor, time_step: float) -> torch.Tensor:
    """The humans one step later at constant velocity (LM-SARL's propagation), (..., N, 5)."""
    nxt = humans.clone()
    nxt[..., 0:2] = humans[..., 0:2] + humans[..., 2:4] * time_step
    return nxt


@dataclass(frozen=True)
class ValueMethod:
    """What a value method plugs into the shared lookahead, checkpoint and learner (its module's ``METHOD``)."""

    name: str
    value_network: type[nn.Module]
    """V(s): built as ``value_network(cfg, seeds)``, called ``(robot, humans, mask[, human_features])``; its
    ``robot_attention(robot, humans, mask)`` gives the robot's weights over [self, humans...] for figures."""
    predictor: type[nn.Module] | None = None
    """The humans' next states, trained jointly (``predictor(cfg, seeds)``); None: constant velocity."""
    human_features: Callable[[torch.Tensor, torch.Tensor, ValueModelConfig], torch.Tensor] | None = None
    """Features of the next humans alone (humans (B, N, 5), mask (B, N) -> (B, N, F)) that V takes as its fourth
    input: the same for all 81 candidates of a state, so the lookahead computes them once per state."""


def value_method(policy: str) -> ValueMethod:
    """The :class:`ValueMethod` of a value policy (its module's ``METHOD``, found through the registry)."""
    if policy not in VALUE_POLICIES:
        raise ValueError(f"{policy!r} is not a value method {VALUE_POLICIES}")
    return method_module(policy).METHOD


# ---------------------------------------------------------------------------------------------------
# The one-step lookahead
# ---------------------------------------------------------------------------------------------------
LOOKAHEAD_CANDIDATES_PER_CALL = 8192
"""(state, action, human) triples per lookahead call in batched validation (:meth:`OneStepLookahead.plan_batch`). A
whole validation batch (100 states x 81 actions x 10 humans) gives LM-SARL tens-of-MB intermediates (its local maps),
which glibc hands out as fresh mmaps that page-fault on every step: a quarter of its validation time was the
kernel's. In calls of this size the same decisions come 1.57x faster (LM-SARL) / 1.33x (MP-RGL); docs/results.md."""


class OneStepLookahead:
    """argmax_a r(s, a) + gamma_bar * V(s'_a) over every action, batched over states and actions.

    :param value_net: V on planning-frame states (B, 9), (B, N, 5), (B, N) -> (B,) (the goal frame, or the world
        for ``input_frame='reference'``).
    :param predictor: the humans' next states (B, N, 5) in the planning frame of s, or None for constant velocity.
    :param terminal_mask: zero V(s'_a) after a predicted collision or arrival. Default False: the reference
        code's lookahead adds gamma_bar * V(s') whatever r says (docs/design.md).
    """

    def __init__(self, value_net, predictor, actions: torch.Tensor, reward: RewardConfig, discount: float,
                 time_step: float, terminal_mask: bool = False,
                 human_features: Callable[[torch.Tensor, torch.Tensor], torch.Tensor] | None = None,
                 input_frame: str = "goal", kinematics: RobotKinematics = HOLONOMIC) -> None:
        self.value_net, self.predictor = value_net, predictor
        self.input_frame = input_frame
        """States and actions are in the planning frame of this input frame (``crowd_sim_node.frames``)."""
        self.kinematics = kinematics
        """The robot's (a unicycle's actions are relative to its heading)."""
        self.actions, self.reward = actions, reward
        self.discount, self.time_step, self.terminal_mask = discount, time_step, terminal_mask
        self.human_features = human_features
        """(next humans, mask) -> what V takes as its fourth input (LM-SARL's local map): computed once per state."""

    def action_values(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """r(s, a) + gamma_bar V(s'_a) for every state and action, (B, 81)."""
        B, N = mask.shape
        A = self.actions.shape[0]
        dt = self.time_step
        if self.predictor is None:
            next_humans = constant_velocity(humans, dt)
        else:
            next_humans = self.predictor(robot, humans, mask)
        velocities = self.kinematics.action_velocities(self.actions[None].expand(B, A, 2), robot[:, None, :])
        reward, r2, h2, m2 = candidate_steps(robot, humans, mask, next_humans, velocities, self.reward, dt,
                                             self.input_frame, self.kinematics)
        if self.human_features is not None:
            # Features of the humans alone (rotation and translation invariant): one per state serves its candidates.
            features = self.human_features(next_humans, mask).repeat_interleave(A, dim=0)
            value = self.value_net(r2, h2, m2, features).reshape(B, A)
        else:
            value = self.value_net(r2, h2, m2).reshape(B, A)
        if self.terminal_mask:
            value = torch.where(reward.collision | reward.reached_goal, torch.zeros_like(value), value)
        return reward.reward + self.discount * value

    @torch.no_grad()
    def plan(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """:return: (B,) chosen action indices."""
        return self.action_values(robot, humans, mask).argmax(dim=1)

    @torch.no_grad()
    def plan_batch(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """:meth:`plan` for a validation batch of any size, in calls of at most
        :data:`LOOKAHEAD_CANDIDATES_PER_CALL` (state, action, human) triples (every state is decided on its own, so
        the chunks change no decision)."""
        per_call = max(1, LOOKAHEAD_CANDIDATES_PER_CALL // (len(self.actions) * max(1, humans.shape[1])))
        return torch.cat([self.plan(robot[i:i + per_call], humans[i:i + per_call], mask[i:i + per_call])
                          for i in range(0, len(robot), per_call)])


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
    """One self-describing file like SG-DQN's (``common.checkpoint``), with ``policy`` naming the method and its
    value network (and predictor) instead of Q and the environment model."""
    cfg: ValueModelConfig = value_net.cfg
    return write_checkpoint(path, {
        **checkpoint_header(sim_config, cfg.input_frame),
        "policy": cfg.policy,
        "model_config": cfg.to_dict(),
        "value_net": weights(value_net),
        "predictor": None if predictor is None else weights(predictor),
        "train_info": dict(train_info or {}, policy=cfg.policy),
    })


def load_value_checkpoint(path: str | Path, expect_scenario: str | None = None,
                          expect_policy: str | None = None, expect_robot: SimConfig | None = None) -> ValueCheckpoint:
    """Load an LM-SARL / MP-RGL checkpoint; a ValueError says why one does not fit (another policy's file,
    another scenario, other sizes)."""
    data, sim_cfg = read_checkpoint(path, expect_scenario, expect_robot)
    policy = checkpoint_policy(data)
    if policy not in VALUE_POLICIES:
        raise ValueError(f"{path} was trained as {policy!r}, not as a value baseline {VALUE_POLICIES}: "
                         f"use --policy {policy}")
    if expect_policy is not None and policy != expect_policy:
        raise ValueError(f"{path} was trained as {policy!r}, not {expect_policy!r}: use --policy {policy}")
    # A checkpoint from before the value projection was an option was trained without it.
    cfg = ValueModelConfig.from_dict({"rgl_value_projection": False, **data["model_config"]})
    parts = value_method(policy)
    value_net = parts.value_network(cfg)
    predictor = None if parts.predictor is None else parts.predictor(cfg)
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
    """The lookahead the method ``cfg.policy`` decides with (training, validation, evaluation alike)."""
    actions = torch.as_tensor(sim_action_table(sim), dtype=torch.float32)
    features = value_method(cfg.policy).human_features
    return OneStepLookahead(value_net, predictor, actions, sim.reward,
                            discount=sim.step_discount(), time_step=sim.time_step, terminal_mask=terminal_mask,
                            human_features=None if features is None else functools.partial(features, cfg=cfg),
                            input_frame=cfg.input_frame, kinematics=RobotKinematics.of(sim))


class _WorldFrameLookahead(nn.Module):
    """World-frame state (1, 9), (1, N, 5), mask (1, N) -> chosen action (1,): the frame transform and the whole
    lookahead as one module, traced per crowd-size bucket like SG-DQN's decision (``common.decision``)."""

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
        self.batch_decision = self.lookahead
        self._plan_world = TracedBuckets(_WorldFrameLookahead(self.lookahead))
        self.input_frame = checkpoint.model_config.input_frame
        self.planning_actions = self.lookahead.actions
        self._actions_float64 = self.planning_actions.double().numpy()
        self.name = name or checkpoint.policy
        self.last_action: int | None = None

    @classmethod
    def from_file(cls, path: str | Path, expect_scenario: str | None = None, expect_policy: str | None = None,
                  terminal_mask: bool = False, expect_robot: SimConfig | None = None) -> "ValueLookaheadPolicy":
        return cls(load_value_checkpoint(path, expect_scenario, expect_policy, expect_robot),
                   terminal_mask=terminal_mask)

    @torch.no_grad()
    def attention(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        """The robot's weights over [self, humans...], (1 + N,) (the value network's ``robot_attention``)."""
        rg, hg, mask = self.planning_frame_batch(robot, humans)
        return self.checkpoint.value_net.robot_attention(rg, hg, mask)[0].numpy()


def value_policy(parts: ValueMethod, cfg: SimConfig, model: str | Path | None = None,
                 planning_depth: int | None = None, planning_width: int | None = None,
                 terminal_mask: bool | None = None) -> ValueLookaheadPolicy:
    """A value method's ``make_policy``: its checkpoint ``model`` (default: the shipped one of ``cfg.scenario``),
    the lookahead's terminal mask (default off, as the reference code); it takes no planning depth or width."""
    if planning_depth not in (None, 1) or planning_width not in (None, PlannerConfig.width):
        raise ValueError(f"{parts.name} decides by a one-step lookahead over all 81 actions: it takes no "
                         f"--planning-depth / --planning-width")
    return ValueLookaheadPolicy.from_file(model or shipped_model(cfg.scenario, parts.name, cfg.robot_kinematics),
                                          expect_scenario=cfg.scenario, expect_policy=parts.name,
                                          terminal_mask=bool(terminal_mask), expect_robot=cfg)


# ---------------------------------------------------------------------------------------------------
# The learner (what sg_dqn_nav.training.train trains)
# ---------------------------------------------------------------------------------------------------
class ValueLearner(SeedStackLearner):
    """V-learning with a target network for S seeds; greedy = the one-step lookahead (with the method's jointly
    trained predictor, if it has one). A method's learner sets ``name``."""

    online = "value_net"
    state_networks = ("value_net", "target_net", "predictor")
    target_width = 1
    """The replay memory caches V_target(s') (one number per transition)."""

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int]) -> None:
        super().__init__(train_cfg, sim_cfg, seeds)
        S = self.seeds
        self.model_cfg = ValueModelConfig(policy=self.name, input_frame=train_cfg.input_frame,
                                          use_heading=self.kinematics.unicycle)
        self.parts = parts = value_method(self.name)
        values, predictors = [], []
        for seed in seeds:
            torch.manual_seed(seed)  # per seed: the initialisation a one-seed run of that seed gets
            values.append(parts.value_network(self.model_cfg))
            if parts.predictor is not None:
                predictors.append(parts.predictor(self.model_cfg))
        self.value_net = stack_seeds(values)
        self.target_net = stack_seeds(values)
        self.target_net.requires_grad_(False)
        self.predictor = stack_seeds(predictors) if predictors else None
        self.optimizer = SeedAdam(self.networks(), S, train_cfg.learning_rate)
        self.lookahead = make_lookahead(SeedsFlattened(self.value_net, S),
                                        None if self.predictor is None else SeedsFlattened(self.predictor, S),
                                        sim_cfg, self.model_cfg)
        self.planning_actions = self.lookahead.actions

    def networks(self) -> list[nn.Module]:
        return [self.value_net] + ([self.predictor] if self.predictor is not None else [])

    @torch.no_grad()
    def greedy(self, robot: torch.Tensor, humans: torch.Tensor) -> torch.Tensor:
        S, X = robot.shape[:2]
        mask = torch.ones(S * X, humans.shape[2], dtype=torch.bool)
        actions = self.lookahead.plan(robot.reshape(S * X, -1), humans.reshape(S * X, *humans.shape[2:]), mask)
        return actions.reshape(S, X)

    def losses(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor | None]:
        v = self.value_net(batch["robot"], batch["humans"], batch["mask"])  # (S, B)
        target = batch["reward"] + self.step_discount * (1.0 - batch["done"]) * batch["next_target_q"][..., 0]
        td = ((target - v) ** 2).mean(dim=-1)
        return td, (None if self.predictor is None else model_loss(self.predictor, batch))

    @torch.no_grad()
    def target_values(self, next_robot: torch.Tensor, next_humans: torch.Tensor,
                      next_mask: torch.Tensor) -> torch.Tensor:
        return self.target_net(next_robot, next_humans, next_mask)[..., None]

    def save_seed_checkpoint(self, s: int, path: str | Path, sim_cfg: SimConfig, info: dict) -> Path:
        value = self.parts.value_network(self.model_cfg)
        value.load_state_dict(unstack_seed(self.value_net, s))
        predictor = None
        if self.predictor is not None:
            predictor = self.parts.predictor(self.model_cfg)
            predictor.load_state_dict(unstack_seed(self.predictor, s))
        return save_value_checkpoint(path, value.eval(), None if predictor is None else predictor.eval(), sim_cfg, info)
