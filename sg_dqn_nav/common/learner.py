"""The learner skeleton every learned method fills in: what ``sg_dqn_nav.training.train.train_seeds`` trains.

The training loop (Algorithm 1) is one loop for every learned method; a learner supplies its networks, its behaviour
policy's greedy choice, its minibatch losses, its target values and its checkpoint content, and this class does the
rest the same way for all: the update step, the target copy, the per-seed training state. Every learner holds S
independent seeds as seed stacks (``sg_dqn_nav.common.layers``); S = 1 is a one-seed run and uses the same code.
"""
from __future__ import annotations

import math
from pathlib import Path

import torch

from crowd_sim_node.config import SimConfig
from crowd_sim_node.kinematics import RobotKinematics

from .layers import unstack_seed
from .optim import SeedAdam


class SeedStackLearner:
    """The shared part of a learner for S seeds. A method's learner sets the class attributes and implements
    :meth:`networks`, :meth:`greedy`, :meth:`losses`, :meth:`target_values` and :meth:`save_seed_checkpoint`;
    its ``__init__`` builds the stacks named in :attr:`state_networks` and :attr:`optimizer`."""

    name: str
    """The method's registry name."""
    online: str
    """The attribute holding the online network (its weights are copied into ``target_net``)."""
    state_networks: tuple[str, ...]
    """The attributes holding seed stacks that a training state saves (an attribute that is None is skipped)."""
    target_width: int
    """Values per transition that the replay memory caches of the target network at s' (Q: one per action, V: 1);
    0: nothing cached, the targets are computed per minibatch (``batch['next_target_q']`` filled by :meth:`losses`)."""
    optimizer: SeedAdam

    def __init__(self, train_cfg, sim_cfg: SimConfig, seeds: list[int]) -> None:
        self.cfg, self.sim_cfg = train_cfg, sim_cfg
        self.seed_list = list(seeds)
        self.seeds = len(self.seed_list)
        self.input_frame = train_cfg.input_frame
        self.step_discount = sim_cfg.step_discount(train_cfg.gamma)
        self.kinematics = RobotKinematics.of(sim_cfg)
        """The robot's; a unicycle robot's networks read its heading (``use_heading``)."""

    # ------------------------------------------------------------------------------ what a method supplies
    def networks(self) -> list[torch.nn.Module]:
        """The stacks that act (switched by :meth:`eval_mode`)."""
        raise NotImplementedError

    def greedy(self, robot: torch.Tensor, humans: torch.Tensor) -> torch.Tensor:
        """Greedy actions for planning-frame states robot (S, X, 9), humans (S, X, N, 5): (S, X) indices."""
        raise NotImplementedError

    def losses(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Per-seed losses (S,) of a minibatch (every tensor leads with (S, B)): the value's TD loss, and the human
        model's loss or None for a method without one."""
        raise NotImplementedError

    def target_values(self, next_robot: torch.Tensor, next_humans: torch.Tensor,
                      next_mask: torch.Tensor) -> torch.Tensor:
        """The target network at (S, X) successor states: (S, X, target_width), what the replay memory caches."""
        raise NotImplementedError

    def save_seed_checkpoint(self, s: int, path: str | Path, sim_cfg: SimConfig, info: dict) -> Path:
        """Seed index ``s``'s networks as a checkpoint file (what ``evaluate --model`` and ``select`` read)."""
        raise NotImplementedError

    # ------------------------------------------------------------------------------------- the same for all
    def eval_mode(self, evaluating: bool) -> None:
        for net in self.networks():
            net.train(not evaluating)

    def update(self, batch: dict[str, torch.Tensor], active: torch.Tensor) -> torch.Tensor:
        """One minibatch step (one backward through both losses) for the active seeds ((S,) bool); returns the
        losses (S, 2): TD, model (NaN without one)."""
        td, model = self.losses(batch)
        self.optimizer.minimize(td if model is None else td + model, active)
        return loss_record(td, model)

    def copy_target(self) -> None:
        self.target_net.load_state_dict(getattr(self, self.online).state_dict())

    def seed_state(self, s: int) -> dict:
        """Seed index ``s``'s part of a training state: its networks and its optimizer moments."""
        state = {name: unstack_seed(getattr(self, name), s) for name in self.state_networks
                 if getattr(self, name) is not None}
        return {**state, "optimizer": self.optimizer.seed_state(s)}

    @torch.no_grad()
    def load_seed_state(self, s: int, state: dict) -> None:
        for name in self.state_networks:
            if getattr(self, name) is None:
                continue
            own = getattr(self, name).state_dict()
            for key, value in state[name].items():
                own[key][s].copy_(value)  # in place: the parameters stay views of the optimizer's buffer
        self.optimizer.load_seed_state(s, state["optimizer"])


def loss_record(td: torch.Tensor, model: torch.Tensor | None) -> torch.Tensor:
    """A minibatch step's losses as :meth:`SeedStackLearner.update` returns them: (S, 2), TD and model (NaN without
    one), detached."""
    return torch.stack([td.detach(), torch.full_like(td, math.nan) if model is None else model.detach()], dim=1)


def model_loss(model: torch.nn.Module, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """Per-seed MSE between a human model's predicted and the real next human states (planning frame of t), padding
    excluded, (S,)."""
    return prediction_loss(model(batch["robot"], batch["humans"], batch["mask"]), batch)


def prediction_loss(pred: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """:func:`model_loss` of given predictions ``pred`` (S, B, N, 5) against ``batch["pred_target"]``."""
    err = (pred - batch["pred_target"]) ** 2
    m = batch["mask"][..., None].float()
    dims = tuple(range(1, err.dim()))
    return (err * m).sum(dim=dims) / (m.sum(dim=dims) * err.shape[-1]).clamp(min=1.0)


