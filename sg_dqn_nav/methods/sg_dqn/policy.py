"""SG-DQN's checkpoints (the dueling DQN's too) and the policy object ``evaluate``, validation and the ROS planner
decide with."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.frames import sim_action_table, to_planning_frame

from ...common.checkpoint import (checkpoint_header, checkpoint_policy, read_checkpoint, shipped_model, weights,
                                  write_checkpoint)
from ...common.decision import TracedBuckets, TracedDecisionPolicy
from ...common.registry import method
from ...common.settings import PlannerConfig
from .networks import DuelingQNetwork, EnvironmentModel, ModelConfig
from .planner import RolloutPlanner, planner_terminal_mask


@dataclass
class Checkpoint:
    q_net: DuelingQNetwork
    env_model: EnvironmentModel
    sim_config: SimConfig
    model_config: ModelConfig
    meta: dict


def save_checkpoint(path: str | Path, q_net: DuelingQNetwork, env_model: EnvironmentModel,
                    sim_config: SimConfig, train_info: dict | None = None, **extra: Any) -> Path:
    """One self-describing file: weights, full config (scenario, frame, action space, reward, network
    sizes), code version and training metrics. ``extra`` entries (e.g. optimizer states) are stored too."""
    return write_checkpoint(path, {
        **checkpoint_header(sim_config, q_net.cfg.input_frame),
        "model_config": q_net.cfg.to_dict(),
        "q_net": weights(q_net),
        "env_model": weights(env_model),
        "train_info": train_info or {},
        **extra,
    })


def load_checkpoint(path: str | Path, expect_scenario: str | None = None,
                    expect_robot: SimConfig | None = None) -> Checkpoint:
    """Load an SG-DQN / dueling-DQN checkpoint, refusing one that does not fit with a ValueError that says why."""
    data, sim_cfg = read_checkpoint(path, expect_scenario, expect_robot)
    policy = checkpoint_policy(data)
    if method(policy).learns != "Q":
        raise ValueError(f"{path} was trained as {policy!r} (a value network, no Q network): use --policy {policy}")
    model_cfg = ModelConfig(**data["model_config"])
    q_net, env_model = DuelingQNetwork(model_cfg), EnvironmentModel(model_cfg)
    try:
        q_net.load_state_dict(data["q_net"])
        env_model.load_state_dict(data["env_model"])
    except RuntimeError as exc:
        raise ValueError(f"{path}: weights do not fit the network sizes {model_cfg}: {exc}") from exc
    q_net.eval()
    env_model.eval()
    meta = {k: v for k, v in data.items() if k not in ("q_net", "env_model")}
    return Checkpoint(q_net, env_model, sim_cfg, model_cfg, meta)


def trained_policy(checkpoint: Checkpoint) -> str:
    """The policy a checkpoint was trained as ('sg_dqn' for checkpoints older than the field)."""
    meta = getattr(checkpoint, "meta", None) or {}
    return checkpoint_policy(meta)


class _WorldFramePlan(torch.nn.Module):
    """World-frame state (1, 9), (1, N, 5) and mask (1, N) -> chosen action index (1,): the goal-frame
    transform and the whole planner as one module, so that one TorchScript trace of it runs a decision in
    a single call."""

    def __init__(self, planner: RolloutPlanner) -> None:
        super().__init__()
        self.q_net, self.env_model = planner.q_net, planner.env_model  # registered: parameters, not constants
        self.planner = planner

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        rg, hg = to_planning_frame(robot, humans, self.planner.input_frame)
        return self.planner.plan(rg, hg, mask)


class SGDQNPolicy(TracedDecisionPolicy):
    """SG-DQN (depth >= 1) or the plain dueling DQN (depth 0) on a trained checkpoint.

    ``predict`` transforms the world-frame state into the episode frame and the network's planning frame, plans,
    and returns the chosen action's velocity turned back into the world frame.
    """

    def __init__(self, checkpoint: Checkpoint, depth: int = PlannerConfig.depth, width: int = PlannerConfig.width,
                 name: str | None = None, terminal_mask: bool = PlannerConfig.terminal_mask) -> None:
        trained_as = trained_policy(checkpoint)
        if depth > 0 and not method(trained_as).models_humans:
            raise ValueError(f"this checkpoint was trained as {trained_as} (planning depth 0, no environment model): "
                             f"use --policy {trained_as}, or an sg_dqn checkpoint for planning")
        self.checkpoint = checkpoint
        sim = checkpoint.sim_config
        self.input_frame = checkpoint.q_net.cfg.input_frame
        self.planning_actions = torch.as_tensor(sim_action_table(sim), dtype=torch.float32)
        self._actions_float64 = self.planning_actions.double().numpy()  # the planner's table, for predict()
        self.planner = RolloutPlanner(
            checkpoint.q_net, checkpoint.env_model if depth > 0 else None, self.planning_actions, sim.reward,
            PlannerConfig(depth=depth, width=width, time_step=sim.time_step,
                          terminal_mask=planner_terminal_mask(checkpoint.q_net.cfg, terminal_mask),
                          discount=sim.step_discount()), self.input_frame, self.kinematics)
        self.batch_decision = self.planner
        self._plan_world = TracedBuckets(_WorldFramePlan(self.planner))
        self.name = name or trained_as
        self.last_action: int | None = None

    @classmethod
    def from_file(cls, path: str | Path, depth: int = PlannerConfig.depth, width: int = PlannerConfig.width,
                  expect_scenario: str | None = None, name: str | None = None,
                  terminal_mask: bool = PlannerConfig.terminal_mask) -> "SGDQNPolicy":
        return cls(load_checkpoint(path, expect_scenario), depth=depth, width=width, name=name,
                   terminal_mask=terminal_mask)

    @torch.no_grad()
    def attention(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        """Robot-row attention weights of the first graph layer, (1 + N,) [self, humans...]."""
        rg, hg, mask = self.planning_frame_batch(robot, humans)
        _, att = self.checkpoint.q_net(rg, hg, mask, return_attention=True)
        return att[0][0, 0].numpy()


def make_policy(cfg: SimConfig, model: str | Path | None = None, planning_depth: int | None = None,
                planning_width: int | None = None, terminal_mask: bool | None = None,
                name: str = "sg_dqn") -> SGDQNPolicy:
    """The ``sg_dqn`` policy of ``sg_dqn_nav.methods.make_policy`` (the dueling DQN's at depth 0, ``name``): the
    checkpoint ``model`` (default: the shipped one of ``cfg.scenario``), planning depth d (default: the registry
    row's, 1) and width k (default ``PlannerConfig.width``), the planner's terminal mask (default on)."""
    path = model or shipped_model(cfg.scenario, name, cfg.robot_kinematics)
    checkpoint = load_checkpoint(path, expect_scenario=cfg.scenario, expect_robot=cfg)
    if trained_policy(checkpoint) != name:
        raise ValueError(f"{path} was trained as {trained_policy(checkpoint)!r}, not {name!r}: use --policy "
                         f"{trained_policy(checkpoint)} (an sg_dqn checkpoint at depth 0 is --policy sg_dqn "
                         f"--planning-depth 0)")
    return SGDQNPolicy(checkpoint, depth=method(name).planning_depth if planning_depth is None else planning_depth,
                       width=PlannerConfig.width if planning_width is None else planning_width, name=name,
                       terminal_mask=PlannerConfig.terminal_mask if terminal_mask is None else terminal_mask)
