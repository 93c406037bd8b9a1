"""SG-DQN's learner (and the dueling DQN's, ``sg_dqn_nav.methods.dueling_dqn``): dueling Q-learning with a target
network for S seeds, optionally with the environment model trained jointly and the online planner as the behaviour
policy's greedy choice.

- :class:`SGDQNLearner` (``sg_dqn``): dueling Q + target + environment model, greedy = the online planner
  (d = 1, k = 10), Double-DQN TD loss + the model's MSE in one backward.
- ``DuelingDQNLearner`` (``dueling_dqn``): the same Q-learning trained at planning depth 0: greedy = argmax Q, no
  environment model (it would go unused; baselines.md §3).
"""
from __future__ import annotations

import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.frames import N_ACTIONS, sim_action_table

from ...common.counterfactual import choose_actions, counterfactual_batch
from ...common.layers import stack_seeds, unstack_seed
from ...common.learner import SeedStackLearner, loss_record, model_loss
from ...common.optim import SeedAdam, SeedsFlattened
from ...common.settings import PlannerConfig
from .networks import DuelingQNetwork, EnvironmentModel, ModelConfig
from .planner import RolloutPlanner, planner_terminal_mask
from .policy import save_checkpoint


def td_loss(q_net: torch.nn.Module, batch: dict[str, torch.Tensor], step_discount: float,
            double_dqn: bool, q: torch.Tensor | None = None) -> torch.Tensor:
    """Per-seed mean (y - Q(s, a))^2, (S,), with y = :func:`td_target`. Every tensor of ``batch`` leads with
    (S, B). ``q``: Q(s, .) of the batch's states, (S, B, A), if already computed."""
    q = q_net(batch["robot"], batch["humans"], batch["mask"]) if q is None else q
    q_sa = q.gather(-1, batch["action"][..., None]).squeeze(-1)
    return ((td_target(q_net, batch, step_discount, double_dqn) - q_sa) ** 2).mean(dim=-1)


@torch.no_grad()
def td_target(q_net: torch.nn.Module, batch: dict[str, torch.Tensor], step_discount: float,
              double_dqn: bool) -> torch.Tensor:
    """y = r + gamma (1 - done) Q'(s', a'), (S, B); a' = argmax Q(s', .) (Double DQN) or argmax Q'(s', .);
    Q'(s', .) = ``batch["next_target_q"]`` (the replay cache)."""
    next_target = batch["next_target_q"]
    if double_dqn:
        next_online = q_net(batch["next_robot"], batch["next_humans"], batch["next_mask"])
        next_value = next_target.gather(-1, next_online.argmax(-1, keepdim=True)).squeeze(-1)
    else:
        next_value = next_target.max(-1).values
    return batch["reward"] + step_discount * (1.0 - batch["done"]) * next_value


COUNTERFACTUAL_STREAM = 1_000_003
"""Added to a seed for its counterfactual-action generator ('random' choice)."""


class QLearner(SeedStackLearner):
    """Dueling Q-learning with a target network for S seeds; optionally an environment model and the
    online planner as the behaviour policy's greedy choice (SG-DQN)."""

    name = "q_learner"
    online = "q_net"
    state_networks = ("q_net", "target_net", "env_model")
    uses_env_model = True
    target_width = N_ACTIONS
    """The replay memory caches Q_target(s', .) (one value per action); 0 (a batch-centred Q, whose values depend on
    the other states of the batch): nothing cached, the targets are computed per minibatch."""

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int], planning_depth: int) -> None:
        super().__init__(train_cfg, sim_cfg, seeds)
        S = self.seeds
        self.model_cfg = ModelConfig.for_training(train_cfg, use_heading=self.kinematics.unicycle)
        if self.model_cfg.dueling_mean == "batch":
            self.target_width = 0
        q, target, env = [], [], []
        for seed in seeds:
            # Per seed, in this order: exactly the initialisation a one-seed run of that seed gets.
            torch.manual_seed(seed)
            q.append(DuelingQNetwork(self.model_cfg))
            target.append(DuelingQNetwork(self.model_cfg))
            env.append(EnvironmentModel(self.model_cfg))
        self.q_net = stack_seeds(q)
        self.target_net = stack_seeds(q)  # the target starts as a copy of Q
        self.target_net.requires_grad_(False)
        # Without a trained model the stack stays at its initialisation (the checkpoint format holds one).
        self.env_model = stack_seeds(env)
        if not self.uses_env_model:
            self.env_model.requires_grad_(False)
        trained = [self.q_net] + ([self.env_model] if self.uses_env_model else [])
        # (Q its own part: the counterfactual 'extra' step moves Q alone)
        self.optimizer = SeedAdam(trained, S, train_cfg.learning_rate, parts=[1] * len(trained))
        self.planning_actions = torch.as_tensor(sim_action_table(sim_cfg), dtype=torch.float32)
        # (their own streams: drawing counterfactual actions leaves the replay sampling as it is)
        self.counterfactual_rngs = [torch.Generator().manual_seed(COUNTERFACTUAL_STREAM + seed) for seed in seeds]
        self.planner = RolloutPlanner(
            SeedsFlattened(self.q_net, S),
            SeedsFlattened(self.env_model, S) if planning_depth > 0 else None,
            self.planning_actions, sim_cfg.reward,
            PlannerConfig(depth=planning_depth, width=train_cfg.planning_width, discount=self.step_discount,
                          time_step=sim_cfg.time_step, terminal_mask=planner_terminal_mask(self.model_cfg)),
            self.input_frame, self.kinematics)

    def networks(self) -> list[torch.nn.Module]:
        return [self.q_net, self.env_model]

    @torch.no_grad()
    def greedy(self, robot: torch.Tensor, humans: torch.Tensor) -> torch.Tensor:
        S, X = robot.shape[:2]
        mask = torch.ones(S * X, humans.shape[2], dtype=torch.bool)
        self.eval_mode(True)
        actions = self.planner.plan(robot.reshape(S * X, -1), humans.reshape(S * X, *humans.shape[2:]), mask)
        self.eval_mode(False)
        return actions.reshape(S, X)

    def update(self, batch: dict[str, torch.Tensor], active: torch.Tensor) -> torch.Tensor:
        """The paper's minibatch step, and with ``counterfactual_actions`` K > 0 the TD step on the minibatch's
        counterfactual transitions (K actions per state, chosen before the step): a second optimizer step
        ('extra', as SG-D3QN) or its loss added to this one's ('joint'). Returns the real minibatch's losses."""
        if not self.cfg.counterfactual_actions:
            return super().update(batch, active)
        # one Q forward of the B states chooses the K actions and gives the real TD loss (and, 'joint', theirs)
        q = self.q_net(batch["robot"], batch["humans"], batch["mask"])
        counterfactual = self.counterfactual_batch(batch, q.detach(), active)
        td, model = self.losses(batch, q)
        loss = td if model is None else td + model
        joint = self.cfg.counterfactual_update == "joint"
        self.optimizer.minimize(loss + self.counterfactual_loss(batch, counterfactual, q) if joint else loss, active)
        if not joint:  # 'extra': a second step, Q only, from Q after the first
            self.optimizer.minimize(self.counterfactual_loss(batch, counterfactual), active, parts=[0])
        return loss_record(td, model)

    @torch.no_grad()
    def counterfactual_batch(self, batch: dict[str, torch.Tensor], q: torch.Tensor,
                             active: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The exact transitions of K actions from each state of ``batch`` (``sg_dqn_nav.common.counterfactual``),
        (S, B * K), chosen by ``q`` = Q(s, .) (S, B, A) for the ``active`` seeds, with the target network's values
        at their successors."""
        cfg = self.cfg
        actions = choose_actions(q, cfg.counterfactual_actions, cfg.counterfactual_choice, self.counterfactual_rngs,
                                 active)
        cf = counterfactual_batch(batch, actions, self.planning_actions, self.sim_cfg.reward, self.sim_cfg.time_step,
                                  self.input_frame, self.kinematics, cfg.terminal_transitions)
        cf["next_target_q"] = self.target_values(cf["next_robot"], cf["next_humans"], cf["next_mask"])
        return cf

    def counterfactual_loss(self, batch: dict[str, torch.Tensor], counterfactual: dict[str, torch.Tensor],
                            q: torch.Tensor | None = None) -> torch.Tensor:
        """Per-seed weighted TD loss (S,) of a :meth:`counterfactual_batch` of ``batch``'s states (its dropped
        terminal transitions weigh 0): Q(s, a') of the K actions from one forward of the B states (``q``, or a new
        one), the targets at their B * K successors."""
        q = self.q_net(batch["robot"], batch["humans"], batch["mask"]) if q is None else q
        S, B, _ = q.shape
        q_sa = q.gather(-1, counterfactual["action"].reshape(S, B, -1)).reshape(S, -1)
        err = (td_target(self.q_net, counterfactual, self.step_discount, self.cfg.double_dqn) - q_sa) ** 2
        weight = counterfactual["weight"]
        return (err * weight).sum(dim=-1) / weight.sum(dim=-1).clamp(min=1.0)

    def seed_state(self, s: int) -> dict:
        return {**super().seed_state(s), "counterfactual_rng": self.counterfactual_rngs[s].get_state()}

    def load_seed_state(self, s: int, state: dict) -> None:
        super().load_seed_state(s, state)
        if "counterfactual_rng" in state:  # (states saved before the option have none: they never drew)
            self.counterfactual_rngs[s].set_state(state["counterfactual_rng"])

    def losses(self, batch: dict[str, torch.Tensor], q: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """:meth:`SeedStackLearner.losses`; ``q``: Q(s, .) of the batch's states if already computed."""
        if self.target_width == 0:
            batch = {**batch, "next_target_q": self.target_values(batch["next_robot"], batch["next_humans"],
                                                                  batch["next_mask"])}
        td = td_loss(self.q_net, batch, self.step_discount, self.cfg.double_dqn, q)
        return td, (model_loss(self.env_model, batch) if self.uses_env_model else None)

    @torch.no_grad()
    def target_values(self, next_robot: torch.Tensor, next_humans: torch.Tensor,
                      next_mask: torch.Tensor) -> torch.Tensor:
        return self.target_net(next_robot, next_humans, next_mask)

    def seed_networks(self, s: int) -> tuple[DuelingQNetwork, EnvironmentModel]:
        """Plain (unstacked) networks of seed index ``s`` for a checkpoint; for a learner without a trained
        environment model, the model at its initialisation (``train_info['policy']`` says which)."""
        q, env = DuelingQNetwork(self.model_cfg), EnvironmentModel(self.model_cfg)
        q.load_state_dict(unstack_seed(self.q_net, s))
        env.load_state_dict(unstack_seed(self.env_model, s))
        return q.eval(), env.eval()

    def save_seed_checkpoint(self, s: int, path, sim_cfg: SimConfig, info: dict):
        q, env = self.seed_networks(s)
        return save_checkpoint(path, q, env, sim_cfg, info)


class SGDQNLearner(QLearner):
    """SG-DQN: the online planner (d = ``planning_depth``, k = ``planning_width``) chooses the greedy
    actions, the environment model trains jointly with Q."""

    name = "sg_dqn"
    uses_env_model = True

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int]) -> None:
        super().__init__(train_cfg, sim_cfg, seeds, train_cfg.planning_depth)
