"""What the training loop trains: the learned policies as *learners*, each for S seeds at once.

:func:`sg_dqn_nav.train.train_seeds` is one loop (Algorithm 1) for every learned policy; a learner supplies
its networks, its behaviour policy's greedy choice, its minibatch update, its target copy and its checkpoint
content. Every learner holds S independent seeds as seed stacks (``sg_dqn_nav.model``: parameters stacked
along a leading dimension, one batched operator for all seeds); S = 1 is a one-seed run and uses the same
code.

- :class:`SGDQNLearner` (``sg_dqn``): dueling Q + target + environment model, greedy = the online planner
  (d = 1, k = 10), Double-DQN TD loss + the model's MSE in one backward.
- :class:`DuelingDQNLearner` (``dueling_dqn``): the same Q-learning trained at planning depth 0: greedy = argmax
  Q, no environment model (it would go unused; baselines.md §3).
- ``lm_sarl`` / ``mp_rgl``: V-learning with a one-step lookahead (``sg_dqn_nav.value_baselines.ValueLearner``,
  the same interface).

Independence of the seeds: the loss is the sum of the per-seed losses (seed s's parameters receive seed s's
gradient only) and :class:`SeedAdam` is element-wise with a step count per seed, so nothing is shared between
seeds (no global gradient norm, no shared statistic).
"""
from __future__ import annotations

import math
import warnings

import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.frames import N_ACTIONS, action_table

from .names import LEARNED_POLICIES
from .model import DuelingQNetwork, EnvironmentModel, ModelConfig, stack_seeds, unstack_seed
from .planner import PlannerConfig, RolloutPlanner, planner_terminal_mask



# Seed s's parameters are strided views into row s of SeedAdam's buffer; autograd accumulates into such a
# pre-set gradient in place and warns (once) that it is not laid out like a fresh one: expected, harmless.
_LAYOUT_WARNING = "grad and param do not obey the gradient layout contract"


class SeedAdam:
    """Adam over seed stacks: torch's fused Adam with one parameter row per seed.

    All parameters live in one (S, P) buffer, seed s's in row s (each module parameter (S, ...) is a view
    into it), and their gradients in another; each row is one tensor of a fused ``torch.optim.Adam``, so a
    step is one fused pass over all parameters with a step count per seed. ``step(active)`` updates only
    the seeds marked active (a seed whose replay memory is not yet full enough skips its update exactly as
    a one-seed run would): the others' rows are left out of that step.
    """

    def __init__(self, modules: list[torch.nn.Module], seeds: int, lr: float, betas=(0.9, 0.999),
                 eps: float = 1e-8) -> None:
        self.params = [p for m in modules for p in m.parameters()]
        if any(p.dim() == 0 or p.shape[0] != seeds for p in self.params):
            raise ValueError("SeedAdam needs seed stacks whose parameters all lead with the seed dimension")
        self.seeds = seeds
        total = sum(p[0].numel() for p in self.params)
        self.flat = torch.empty(seeds, total)
        self.flat_grad = torch.zeros(seeds, total)
        offset = 0
        for p in self.params:
            n = p[0].numel()
            self.flat[:, offset:offset + n] = p.detach().reshape(seeds, n)
            p.data = self.flat[:, offset:offset + n].view(p.shape)
            # A pre-set .grad is accumulated into in place by autograd: every gradient lands in flat_grad.
            p.grad = self.flat_grad[:, offset:offset + n].view(p.shape)
            offset += n
        self.rows = [self.flat[s] for s in range(seeds)]
        self.grad_rows = [self.flat_grad[s] for s in range(seeds)]
        self.adam = torch.optim.Adam(self.rows, lr=lr, betas=betas, eps=eps, fused=True)

    def zero_grad(self) -> None:
        self.flat_grad.zero_()

    def minimize(self, per_seed_loss: torch.Tensor, active: torch.Tensor) -> None:
        """One step on the sum of the active seeds' losses ((S,)): seed s's parameters get seed s's gradient
        only, inactive seeds get a zero gradient and are left out of the step."""
        self.zero_grad()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_LAYOUT_WARNING)
            (per_seed_loss * active).sum().backward()
        self.step(active)

    @torch.no_grad()
    def step(self, active: torch.Tensor | None = None) -> None:
        """One Adam step for the seeds in ``active`` ((S,) bool; default all)."""
        for s, row in enumerate(self.rows):
            # Adam skips a parameter without a gradient: no moment update, no step count.
            row.grad = self.grad_rows[s] if active is None or bool(active[s]) else None
        self.adam.step()

    def steps(self) -> list[float]:
        """Adam steps taken per seed."""
        return [float(self.adam.state[row]["step"]) if row in self.adam.state else 0.0 for row in self.rows]

    def seed_state(self, s: int) -> dict:
        st = self.adam.state.get(self.rows[s])
        if not st:
            return {"steps": 0.0}
        return {"exp_avg": st["exp_avg"].clone(), "exp_avg_sq": st["exp_avg_sq"].clone(), "steps": float(st["step"])}

    def load_seed_state(self, s: int, state: dict) -> None:
        if state["steps"] == 0:
            self.adam.state.pop(self.rows[s], None)
            return
        self.adam.state[self.rows[s]] = {"step": torch.tensor(state["steps"], dtype=torch.float32),
                                         "exp_avg": state["exp_avg"].clone(), "exp_avg_sq": state["exp_avg_sq"].clone()}


class _SeedsFlattened(torch.nn.Module):
    """A seed stack seen with the seeds folded into the batch: inputs (S * X, ...) -> outputs (S * X, ...),
    seed-major, so the one-stack planner code (:class:`RolloutPlanner`) plans for every seed at once."""

    def __init__(self, stack: torch.nn.Module, seeds: int) -> None:
        super().__init__()
        self.stack, self.seeds = stack, seeds

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor,
                *extra: torch.Tensor) -> torch.Tensor:
        S = self.seeds
        out = self.stack(robot.reshape(S, -1, robot.shape[-1]), humans.reshape(S, -1, *humans.shape[1:]),
                         mask.reshape(S, -1, mask.shape[-1]), *(x.reshape(S, -1, *x.shape[1:]) for x in extra))
        return out.reshape(-1, *out.shape[2:])


def td_loss(q_net: torch.nn.Module, batch: dict[str, torch.Tensor], step_discount: float,
            double_dqn: bool) -> torch.Tensor:
    """Per-seed mean (y - Q(s, a))^2, (S,), with y = :func:`td_target`. Every tensor of ``batch`` leads with
    (S, B)."""
    q_sa = q_net(batch["robot"], batch["humans"], batch["mask"]).gather(-1, batch["action"][..., None]).squeeze(-1)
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


def model_loss(env_model: torch.nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """Per-seed MSE between predicted and real next human states (goal frame of t), padding excluded, (S,)."""
    return prediction_loss(env_model(batch["robot"], batch["humans"], batch["mask"]), batch)


def prediction_loss(pred: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """:func:`model_loss` of given predictions ``pred`` (S, B, N, 5) against ``batch["pred_target"]``."""
    err = (pred - batch["pred_target"]) ** 2
    m = batch["mask"][..., None].float()
    dims = tuple(range(1, err.dim()))
    return (err * m).sum(dim=dims) / (m.sum(dim=dims) * err.shape[-1]).clamp(min=1.0)


class QLearner:
    """Dueling Q-learning with a target network for S seeds; optionally an environment model and the
    online planner as the behaviour policy's greedy choice (SG-DQN)."""

    name = "q_learner"
    uses_env_model = True
    target_width = N_ACTIONS
    """The replay memory caches Q_target(s', .) (one value per action); 0 (a batch-centred Q, whose values depend on
    the other states of the batch): nothing cached, the targets are computed per minibatch."""

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int], planning_depth: int) -> None:
        self.cfg, self.sim_cfg = train_cfg, sim_cfg
        self.seed_list = list(seeds)
        S = self.seeds = len(seeds)
        self.model_cfg = ModelConfig.for_training(train_cfg)
        if self.model_cfg.dueling_mean == "batch":
            self.target_width = 0
        self.input_frame = train_cfg.input_frame
        self.step_discount = sim_cfg.step_discount(train_cfg.gamma)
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
        self.optimizer = SeedAdam(trained, S, train_cfg.learning_rate)
        self.planning_actions = torch.as_tensor(action_table(sim_cfg.robot_v_pref), dtype=torch.float32)
        self.planner = RolloutPlanner(
            _SeedsFlattened(self.q_net, S),
            _SeedsFlattened(self.env_model, S) if planning_depth > 0 else None,
            self.planning_actions, sim_cfg.reward,
            PlannerConfig(depth=planning_depth, width=train_cfg.planning_width, discount=self.step_discount,
                          time_step=sim_cfg.time_step, terminal_mask=planner_terminal_mask(self.model_cfg)),
            self.input_frame)

    # ---------------------------------------------------------------------------------- acting
    def eval_mode(self, evaluating: bool) -> None:
        for net in (self.q_net, self.env_model):
            net.train(not evaluating)

    @torch.no_grad()
    def greedy(self, robot: torch.Tensor, humans: torch.Tensor) -> torch.Tensor:
        """Greedy actions for planning-frame states robot (S, X, 9), humans (S, X, N, 5): (S, X) indices."""
        S, X = robot.shape[:2]
        mask = torch.ones(S * X, humans.shape[2], dtype=torch.bool)
        self.eval_mode(True)
        actions = self.planner.plan(robot.reshape(S * X, -1), humans.reshape(S * X, *humans.shape[2:]), mask)
        self.eval_mode(False)
        return actions.reshape(S, X)

    # -------------------------------------------------------------------------------- learning
    def update(self, batch: dict[str, torch.Tensor], active: torch.Tensor) -> torch.Tensor:
        """One minibatch step for the active seeds; returns the losses (S, 2): TD, model (NaN if none)."""
        if self.target_width == 0:
            batch = {**batch, "next_target_q": self.target_values(batch["next_robot"], batch["next_humans"],
                                                                  batch["next_mask"])}
        q_l = td_loss(self.q_net, batch, self.step_discount, self.cfg.double_dqn)
        total = q_l
        if self.uses_env_model:
            m_l = model_loss(self.env_model, batch)
            total = total + m_l
        else:
            m_l = torch.full_like(q_l, math.nan)
        self.optimizer.minimize(total, active)
        return torch.stack([q_l.detach(), m_l.detach()], dim=1)

    @torch.no_grad()
    def target_values(self, next_robot: torch.Tensor, next_humans: torch.Tensor,
                      next_mask: torch.Tensor) -> torch.Tensor:
        """Q_target(s', .) for (S, X) successor states: (S, X, 81), what the replay memory caches."""
        return self.target_net(next_robot, next_humans, next_mask)

    def copy_target(self) -> None:
        self.target_net.load_state_dict(self.q_net.state_dict())

    # ------------------------------------------------------------------------------ checkpoints
    def seed_networks(self, s: int) -> tuple[DuelingQNetwork, EnvironmentModel]:
        """Plain (unstacked) networks of seed index ``s`` for a checkpoint; for a learner without a trained
        environment model, the model at its initialisation (``train_info['policy']`` says which)."""
        q, env = DuelingQNetwork(self.model_cfg), EnvironmentModel(self.model_cfg)
        q.load_state_dict(unstack_seed(self.q_net, s))
        env.load_state_dict(unstack_seed(self.env_model, s))
        return q.eval(), env.eval()

    def save_seed_checkpoint(self, s: int, path, sim_cfg: SimConfig, info: dict):
        """Seed index ``s``'s networks as a checkpoint file (what ``evaluate --model`` and ``select`` read)."""
        from .sgdqn import save_checkpoint

        q, env = self.seed_networks(s)
        return save_checkpoint(path, q, env, sim_cfg, info)

    def seed_state(self, s: int) -> dict:
        return {"q_net": unstack_seed(self.q_net, s), "target_net": unstack_seed(self.target_net, s),
                "env_model": unstack_seed(self.env_model, s), "optimizer": self.optimizer.seed_state(s)}

    @torch.no_grad()
    def load_seed_state(self, s: int, state: dict) -> None:
        for name in ("q_net", "target_net", "env_model"):
            own = getattr(self, name).state_dict()
            for key, value in state[name].items():
                own[key][s].copy_(value)  # in place: the parameters stay views of the optimizer's buffer
        self.optimizer.load_seed_state(s, state["optimizer"])


class SGDQNLearner(QLearner):
    """SG-DQN: the online planner (d = ``planning_depth``, k = ``planning_width``) chooses the greedy
    actions, the environment model trains jointly with Q."""

    name = "sg_dqn"
    uses_env_model = True

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int]) -> None:
        super().__init__(train_cfg, sim_cfg, seeds, train_cfg.planning_depth)


class DuelingDQNLearner(QLearner):
    """The dueling (double) DQN baseline: trained at planning depth 0 (greedy = argmax Q), Q only."""

    name = "dueling_dqn"
    uses_env_model = False

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int]) -> None:
        super().__init__(train_cfg, sim_cfg, seeds, 0)


def make_learner(policy: str, train_cfg, sim_cfg: SimConfig, seeds: list[int]):
    """The learner of ``policy`` for these seeds (a :class:`QLearner`, or a value learner of
    ``sg_dqn_nav.value_baselines`` with the same interface)."""
    from .value_baselines import LMSARLLearner, MPRGLLearner

    learners = {"sg_dqn": SGDQNLearner, "dueling_dqn": DuelingDQNLearner, "lm_sarl": LMSARLLearner,
                "mp_rgl": MPRGLLearner}
    if policy not in learners:
        raise ValueError(f"no trainer for policy {policy!r}: trainable policies are {LEARNED_POLICIES}")
    return learners[policy](train_cfg, sim_cfg, seeds)
