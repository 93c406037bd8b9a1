"""Online planning: the paper's Eq. 12 rollout refinement of Q, batched over states and candidates.

For a state s, depth d and width k::

    Q^0(s, a) = Q(s, a)
    Q^d(s, a) = d/(d+1) Q(s, a) + 1/(d+1) (r(s, a) + gamma * (1 - done) * max_{a' in top-k} Q^{d-1}(s', a'))

where the top-k actions come from Q, the humans' next states from the learned environment model (one
prediction per state, shared by all candidates: the robot is invisible), the robot's next state from
exact holonomic kinematics, and r from the same reward function as the simulator. d = 0 is greedy Q
(the plain dueling DQN); k = 1 always returns the top-Q action. For d = 1 this is the reference
code's (r + gamma max Q(s') + Q(s, a)) / 2. ``done`` (a predicted collision or arrival) stops the
bootstrap, consistent with training on terminal transitions (``terminal_mask``).

Everything runs on batches: one Q forward and one environment-model forward per depth level.
"""
from __future__ import annotations

import torch

from crowd_sim_node.config import RewardConfig
from crowd_sim_node.kinematics import HOLONOMIC, RobotKinematics

from ...common.settings import PlannerConfig
from ...common.successors import candidate_steps
from .networks import DuelingQNetwork, EnvironmentModel, ModelConfig


def planner_terminal_mask(model_cfg: ModelConfig, wanted: bool = PlannerConfig.terminal_mask) -> bool:
    """Whether the planner may use its terminal mask with these Q networks: not with a batch-centred Q
    (``dueling_mean = 'batch'``), whose values carry a constant per forward call that a zeroed bootstrap would
    compare against (the reference's planner, the one that Q form comes from, has no mask)."""
    return wanted and model_cfg.dueling_mean == "sample"


class RolloutPlanner:
    """Chooses actions for a batch of planning-frame states (goal frame, or world for 'reference') with Q^d
    refinement."""

    def __init__(self, q_net: DuelingQNetwork, env_model: EnvironmentModel | None,
                 actions: torch.Tensor, reward: RewardConfig, cfg: PlannerConfig, input_frame: str = "goal",
                 kinematics: RobotKinematics = HOLONOMIC) -> None:
        """:param actions: (81, 2) action velocities in the planning frame of ``input_frame``, m/s.
        :param input_frame: states come (and successors are formed) in its planning frame
            (``crowd_sim_node.frames.to_planning_frame``).
        :param kinematics: the robot's (a unicycle's ``actions`` are relative to its heading)."""
        if cfg.depth > 0 and env_model is None:
            raise ValueError("planning depth > 0 needs an environment model")
        self.q_net, self.env_model = q_net, env_model
        self.input_frame = input_frame
        self.kinematics = kinematics
        self.actions = actions
        self.reward, self.cfg = reward, cfg

    def q_values(self, robot, humans, mask) -> torch.Tensor:
        return self.q_net(robot, humans, mask)

    def _expand(self, robot, humans, mask, q, width):
        """Top-``width`` candidates of each state and their predicted successors (goal frame of s)."""
        top_q, top_a = torch.topk(q, width, dim=1)  # (B, k)
        next_humans = self.env_model(robot, humans, mask)  # (B, N, 5), one prediction per state
        velocities = self.kinematics.action_velocities(self.actions[top_a], robot[:, None, :])
        reward, r2, h2, m2 = candidate_steps(robot, humans, mask, next_humans, velocities, self.reward,
                                             self.cfg.time_step, self.input_frame, self.kinematics)
        done = reward.collision | reward.reached_goal
        return top_q, top_a, reward.reward, done, r2, h2, m2

    def _value(self, robot, humans, mask, depth) -> torch.Tensor:
        """max_a Q^depth(s, a) over the candidates, (B,)."""
        q = self.q_values(robot, humans, mask)
        if depth == 0:
            return q.max(dim=1).values
        return self._refined(robot, humans, mask, q, depth)[0].max(dim=1).values

    def _refined(self, robot, humans, mask, q, depth):
        width = min(self.cfg.width, q.shape[1])
        top_q, top_a, reward, done, r2, h2, m2 = self._expand(robot, humans, mask, q, width)
        next_value = self._value(r2, h2, m2, depth - 1).reshape(-1, width)
        if self.cfg.terminal_mask:
            next_value = torch.where(done, torch.zeros_like(next_value), next_value)
        refined = (depth * top_q + reward + self.cfg.discount * next_value) / (depth + 1)
        return refined, top_a

    @torch.no_grad()
    def plan(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """:param robot: (B, 9) goal frame; :param humans: (B, N, 5); :param mask: (B, N) bool.
        :return: (B,) chosen action indices."""
        q = self.q_values(robot, humans, mask)
        if self.cfg.depth == 0 or self.cfg.width == 1:
            return q.argmax(dim=1)
        refined, top_a = self._refined(robot, humans, mask, q, self.cfg.depth)
        return top_a.gather(1, refined.argmax(dim=1, keepdim=True)).squeeze(1)

    def plan_batch(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """:meth:`plan` for a validation batch of any size (its tensors are small: one call)."""
        return self.plan(robot, humans, mask)
