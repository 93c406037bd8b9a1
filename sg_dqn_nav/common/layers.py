"""Seed-stacked layers: the building blocks of every learned method's networks.

Built with ``seeds=S`` (or by :func:`stack_seeds` from S trained networks), a module holds S independent parameter
sets stacked along a leading dimension (a Linear's weight is (S, out, in)) and takes inputs with a leading seed
dimension: one batched operator computes all S networks (training several seeds at once). Seed s of a stack is
exactly the plain network whose parameters are the s-th slices (:func:`unstack_seed`).
"""
from __future__ import annotations

import functools

import torch
from torch import nn
from torch.nn import functional as F

NEG = -1e9
"""The logit that masks an entry out of a softmax."""

#: The MLP activations by name (``ModelConfig.activation``): 'reference_leaky' is the reference code's helper ``mlp``,
#: LeakyReLU with a *negative* slope, -0.2 (x < 0 -> -0.2 x >= 0).
ACTIVATIONS = {"relu": nn.ReLU, "reference_leaky": functools.partial(nn.LeakyReLU, negative_slope=-0.2)}


def seed_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None) -> torch.Tensor:
    """``F.linear`` for a plain weight (out, in); for a seed stack (S, out, in) with x (S, ..., in), one
    batched matrix product that applies seed s's weight to x[s]."""
    if weight.dim() == 2:
        return F.linear(x, weight, bias)
    S, out_features = weight.shape[0], weight.shape[1]
    flat = x.reshape(S, -1, x.shape[-1])
    if out_features == 1:
        # A matrix-vector product: BLAS picks another kernel for one seed than for several, which would
        # make a seed's numbers depend on how many seeds share the stack; a multiply-and-sum does not.
        y = (flat * weight).sum(-1, keepdim=True)
        return (y if bias is None else y + bias[:, None, :]).reshape(*x.shape[:-1], 1)
    if S == 1:
        # One seed: the same numbers as the batched product (checked), at the cost of a plain one.
        b = None if bias is None else bias.view(out_features)
        return F.linear(x, weight.view(out_features, -1), b)
    if bias is None:
        y = torch.bmm(flat, weight.transpose(1, 2))
    else:
        y = torch.baddbmm(bias[:, None, :], flat, weight.transpose(1, 2))
    return y.reshape(*x.shape[:-1], out_features)


def matvec(matrix: torch.Tensor, vector: torch.Tensor) -> torch.Tensor:
    """matrix @ vector, (out, in) @ (in,); seed stacks (S, out, in) @ (S, in) -> (S, out)."""
    if matrix.dim() == 2:
        return matrix @ vector
    return (matrix @ vector[..., None]).squeeze(-1)


class Linear(nn.Linear):
    """``nn.Linear`` (same parameter names and initialisation), or with ``seeds=S`` a stack of S of them."""

    def __init__(self, in_features: int, out_features: int, bias: bool = True, seeds: int | None = None) -> None:
        super().__init__(in_features, out_features, bias)
        if seeds is not None:
            # Stacks are filled by stack_seeds (per-seed initialisation); this shape is what matters here.
            self.weight = nn.Parameter(self.weight.detach().expand(seeds, -1, -1).clone())
            if bias:
                self.bias = nn.Parameter(self.bias.detach().expand(seeds, -1).clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return seed_linear(x, self.weight, self.bias)


def mlp(sizes: list[int], last_relu: bool, seeds: int | None = None, activation: str = "relu") -> nn.Sequential:
    """Linear layers of ``sizes`` with the :data:`ACTIVATIONS` entry ``activation`` between them (and after the
    last if ``last_relu``)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(Linear(a, b, seeds=seeds))
        if i < len(sizes) - 2 or last_relu:
            layers.append(ACTIVATIONS[activation]())
    return nn.Sequential(*layers)


def masked_softmax(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Softmax over the last dim with masked entries exactly 0 (an all-masked row gives all zeros)."""
    logits = logits.masked_fill(~mask, NEG)
    e = torch.exp(logits - logits.amax(dim=-1, keepdim=True)) * mask
    return e / e.sum(dim=-1, keepdim=True).clamp(min=1e-30)


def stack_seeds(networks: list[nn.Module]) -> nn.Module:
    """One seed stack holding these S networks (same class and config), parameters copied, seed s =
    ``networks[s]``."""
    first = networks[0]
    if any(type(n) is not type(first) or n.cfg != first.cfg for n in networks):
        raise ValueError("stack_seeds needs networks of one class and one ModelConfig")
    stacked = type(first)(first.cfg, seeds=len(networks))
    states = [n.state_dict() for n in networks]
    stacked.load_state_dict({k: torch.stack([st[k] for st in states]) for k in states[0]})
    return stacked


def unstack_seed(stacked: nn.Module, seed_index: int) -> dict[str, torch.Tensor]:
    """The state dict of seed ``seed_index`` of a stack: loads into the plain network of the same class."""
    return {k: v[seed_index].detach().clone() for k, v in stacked.state_dict().items()}
