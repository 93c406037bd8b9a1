"""Optimisation over seed stacks: :class:`SeedAdam` (one Adam per seed in one fused pass) and
:class:`SeedsFlattened` (a stack seen with its seeds folded into the batch).

Independence of the seeds: a learner's loss is the sum of the per-seed losses (seed s's parameters receive seed s's
gradient only) and :class:`SeedAdam` is element-wise with a step count per seed, so nothing is shared between seeds
(no global gradient norm, no shared statistic).
"""
from __future__ import annotations

import warnings

import torch


# Seed s's parameters are strided views into row s of SeedAdam's buffer; autograd accumulates into such a
# pre-set gradient in place and warns (once) that it is not laid out like a fresh one: expected, harmless.
_LAYOUT_WARNING = "grad and param do not obey the gradient layout contract"


class SeedAdam:
    """Adam over seed stacks: torch's fused Adam with one parameter row per seed (and per part).

    All parameters live in one (S, P) buffer, seed s's in row s (each module parameter (S, ...) is a view
    into it), and their gradients in another; each row is one tensor of a fused ``torch.optim.Adam``, so a
    step is one fused pass over all parameters with a step count per seed. ``step(active)`` updates only
    the seeds marked active (a seed whose replay memory is not yet full enough skips its update exactly as
    a one-seed run would): the others' rows are left out of that step. With ``parts``, each row is cut into
    one tensor per part (consecutive modules), and ``step(parts=...)`` steps some parts only (a Q-only step of a
    learner whose Q and environment model share the optimizer); Adam being element-wise, stepping every part is
    the same update as one row.
    """

    def __init__(self, modules: list[torch.nn.Module], seeds: int, lr: float, betas=(0.9, 0.999),
                 eps: float = 1e-8, parts: list[int] | None = None) -> None:
        """:param parts: how many of ``modules``, in order, each part holds (default: one part of them all)."""
        parts = [len(modules)] if parts is None else list(parts)
        if sum(parts) != len(modules) or min(parts) < 1:
            raise ValueError(f"parts {parts} must split the {len(modules)} modules into non-empty runs")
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
        widths = [sum(p[0].numel() for m in modules[sum(parts[:i]):sum(parts[:i + 1])] for p in m.parameters())
                  for i in range(len(parts))]
        bounds = [(sum(widths[:i]), sum(widths[:i + 1])) for i in range(len(widths))]
        self.rows = [[self.flat[s, a:b] for s in range(seeds)] for a, b in bounds]
        """Per part, per seed: the tensors Adam steps."""
        self.grad_rows = [[self.flat_grad[s, a:b] for s in range(seeds)] for a, b in bounds]
        self.adam = torch.optim.Adam([row for part in self.rows for row in part], lr=lr, betas=betas, eps=eps,
                                     fused=True)

    def zero_grad(self) -> None:
        self.flat_grad.zero_()

    def minimize(self, per_seed_loss: torch.Tensor, active: torch.Tensor, parts: list[int] | None = None) -> None:
        """One step on the sum of the active seeds' losses ((S,)): seed s's parameters get seed s's gradient
        only, inactive seeds get a zero gradient and are left out of the step (so are the parts not in ``parts``;
        default all)."""
        self.zero_grad()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_LAYOUT_WARNING)
            (per_seed_loss * active).sum().backward()
        self.step(active, parts)

    @torch.no_grad()
    def step(self, active: torch.Tensor | None = None, parts: list[int] | None = None) -> None:
        """One Adam step for the seeds in ``active`` ((S,) bool; default all) and the ``parts`` (default all)."""
        for i, (rows, grads) in enumerate(zip(self.rows, self.grad_rows)):
            for s, row in enumerate(rows):
                # Adam skips a parameter without a gradient: no moment update, no step count.
                stepped = (parts is None or i in parts) and (active is None or bool(active[s]))
                row.grad = grads[s] if stepped else None
        self.adam.step()

    def steps(self) -> list[float]:
        """Adam steps taken per seed (by its first part)."""
        return [self._steps(self.rows[0][s]) for s in range(self.seeds)]

    def _steps(self, row: torch.Tensor) -> float:
        return float(self.adam.state[row]["step"]) if row in self.adam.state else 0.0

    def seed_state(self, s: int) -> dict:
        """Seed ``s``'s moments and step count, its parts' concatenated (the one-part form) while every part has
        taken the same steps, else ``{"parts": [one such dict per part]}``."""
        parts = [self._row_state(rows[s]) for rows in self.rows]
        if len({part["steps"] for part in parts}) > 1:
            return {"parts": parts}
        if parts[0]["steps"] == 0:
            return {"steps": 0.0}
        return {"exp_avg": torch.cat([p["exp_avg"] for p in parts]),
                "exp_avg_sq": torch.cat([p["exp_avg_sq"] for p in parts]), "steps": parts[0]["steps"]}

    def _row_state(self, row: torch.Tensor) -> dict:
        st = self.adam.state.get(row)
        if not st:
            return {"steps": 0.0}
        return {"exp_avg": st["exp_avg"].clone(), "exp_avg_sq": st["exp_avg_sq"].clone(), "steps": float(st["step"])}

    def load_seed_state(self, s: int, state: dict) -> None:
        if "parts" in state:
            parts = state["parts"]
        else:  # the one-part form: cut into the parts
            widths = [rows[s].numel() for rows in self.rows]
            cuts = [sum(widths[:i]) for i in range(len(widths) + 1)]
            parts = [state if state["steps"] == 0 else
                     {"steps": state["steps"], "exp_avg": state["exp_avg"][a:b], "exp_avg_sq": state["exp_avg_sq"][a:b]}
                     for a, b in zip(cuts, cuts[1:])]
        for rows, part in zip(self.rows, parts):
            if part["steps"] == 0:
                self.adam.state.pop(rows[s], None)
                continue
            self.adam.state[rows[s]] = {"step": torch.tensor(part["steps"], dtype=torch.float32),
                                        "exp_avg": part["exp_avg"].clone(), "exp_avg_sq": part["exp_avg_sq"].clone()}


class SeedsFlattened(torch.nn.Module):
    """A seed stack seen with the seeds folded into the batch: inputs (S * X, ...) -> outputs (S * X, ...),
    seed-major, so one-stack decision code (SG-DQN's rollout planner, the value lookahead) decides for every seed at
    once."""

    def __init__(self, stack: torch.nn.Module, seeds: int) -> None:
        super().__init__()
        self.stack, self.seeds = stack, seeds

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, mask: torch.Tensor,
                *extra: torch.Tensor) -> torch.Tensor:
        S = self.seeds
        out = self.stack(robot.reshape(S, -1, robot.shape[-1]), humans.reshape(S, -1, *humans.shape[1:]),
                         mask.reshape(S, -1, mask.shape[-1]), *(x.reshape(S, -1, *x.shape[1:]) for x in extra))
        return out.reshape(-1, *out.shape[2:])
