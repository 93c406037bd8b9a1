"""Where a training minibatch update spends its time, and three rewrites of it that were tried and not kept.

One SG-DQN update (batch 100 per seed, S seeds stacked) on a replay memory of random goal-frame
transitions, one torch thread:

- ``--split``: the update's phases timed one by one (sampling, the Q forward on s, the Double-DQN online
  forward on s', the environment model's forward, the joint backward, the Adam step), medians over updates.
- the variants, interleaved round by round in one process on the same minibatches (the ratio to ``base``
  is the median of the per-round ratios, which is what survives the machine's 3-5x speed swings):
  ``base`` (the trainer's update), ``merged_encoders`` (the Q network's and the environment model's graph
  encoders run as one stack of 2S encoders on s, their weights stacked for each update), ``detached_max``
  (the softmax's max shift outside autograd: the same gradient up to rounding, without amax's backward),
  ``mulsum_attention`` (alpha @ h as a broadcast multiply and sum instead of a batched matrix product).

    python benchmarks/bench_update_variants.py --split --seeds-counts 1 6
    python benchmarks/bench_update_variants.py --scenario complex --seeds-counts 1 --rounds 7

The variants change floating-point rounding (not the function), so adopting one would change the numbers of
a seeded training run; docs/results.md says what they measured and why none was kept.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from crowd_sim_node.config import SimConfig  # noqa: E402
from sg_dqn_nav import model as model_module  # noqa: E402
from sg_dqn_nav.methods import make_learner
from sg_dqn_nav.common.learner import model_loss, prediction_loss
from sg_dqn_nav.methods.sg_dqn.learner import td_target  # noqa: E402
from sg_dqn_nav.methods.sg_dqn.networks import GraphEncoder  # noqa: E402
from sg_dqn_nav.training.train import ReplayMemory
from sg_dqn_nav.training.config import TrainConfig  # noqa: E402

BATCH = 100


def filled_learner(scenario: str, S: int, transitions: int = 5000):
    """An SG-DQN learner for S seeds and a replay memory holding ``transitions`` random goal-frame-like
    transitions per seed (target values cached), as the trainer has them after a few hundred episodes."""
    sim = SimConfig.for_scenario(scenario)
    learner = make_learner("sg_dqn", TrainConfig(scenario=scenario), sim, list(range(S)))
    memory = ReplayMemory(4 * transitions, sim.human_num, S)
    rng = np.random.default_rng(0)
    n = transitions
    for s in range(S):
        robot = np.column_stack([rng.normal(size=(n, 4)), np.full(n, 0.3), rng.normal(size=(n, 2)), np.ones(n),
                                 np.full(n, 1.57)])
        humans = rng.normal(size=(n, sim.human_num, 5))
        humans[..., 4] = 0.3
        memory.add(robot, humans, rng.integers(0, 81, n), rng.normal(size=n), robot, humans, np.zeros(n), seed=s)
    memory.sync_target_q(learner)
    return learner, memory


# ------------------------------------------------------------------------------------------ variants
_BASE_ATTENTION = model_module.GraphAttentionLayer.forward


def _attention_forward(detach_max: bool, mulsum: bool):
    """GraphAttentionLayer.forward (the default attention_hidden = 0 path) with one of the two rewrites."""
    def forward(self, h, adjacency):
        w_q = self.att_q.weight @ self.query.weight
        b_q = model_module._matvec(self.att_q.weight, self.query.bias) + self.att_q.bias
        w_k = self.att_k.weight @ self.key.weight
        b_k = model_module._matvec(self.att_k.weight, self.key.bias)
        q, k = model_module.seed_linear(h, w_q, b_q), model_module.seed_linear(h, w_k, b_k)
        logits = F.leaky_relu(q + k.transpose(-1, -2), 0.2).masked_fill(~adjacency, model_module._NEG)
        shift = logits.amax(dim=-1, keepdim=True)
        e = torch.exp(logits - (shift.detach() if detach_max else shift))
        alpha = e / e.sum(dim=-1, keepdim=True)
        mixed = (alpha[..., None] * h[..., None, :, :]).sum(-2) if mulsum else alpha @ h
        return F.relu(mixed), alpha
    return forward


def _merged_encoders_update(learner, batch, active) -> None:
    """The trainer's update with the two encoders that read s run as one stack of 2S encoders."""
    S = learner.seeds
    shell = getattr(learner, "_bench_shell", None)
    if shell is None:
        shell = learner._bench_shell = GraphEncoder(learner.model_cfg, seeds=2 * S)
    q_enc = dict(learner.q_net.encoder.named_parameters())
    env_enc = dict(learner.env_model.encoder.named_parameters())
    joint = {k: torch.stack([q_enc[k], env_enc[k]], 1).reshape(2 * S, *q_enc[k].shape[1:]) for k in q_enc}

    def twice(x):
        return x[:, None].expand(S, 2, *x.shape[1:]).reshape(2 * S, *x.shape[1:])

    H, _ = torch.func.functional_call(shell, joint, (twice(batch["robot"]), twice(batch["humans"]),
                                                     twice(batch["mask"])))
    H = H.view(S, 2, *H.shape[1:])
    q_net = learner.q_net
    z = q_net.trunk(H[:, 0, :, 0, :])
    adv = q_net.advantage(z)
    q_sa = (q_net.value(z) + adv - adv.mean(-1, keepdim=True)).gather(-1, batch["action"][..., None]).squeeze(-1)
    target = td_target(q_net, batch, learner.step_discount, learner.cfg.double_dqn)
    m_loss = prediction_loss(batch["humans"] + learner.env_model.head(H[:, 1, :, 1:, :]), batch)
    learner.optimizer.minimize(((target - q_sa) ** 2).mean(-1) + m_loss, active)


def _trainer_update(learner, batch, active) -> None:
    learner.update(batch, active)


VARIANTS = {  # name: (GraphAttentionLayer.forward, update function)
    "base": (_BASE_ATTENTION, _trainer_update),
    "merged_encoders": (_BASE_ATTENTION, _merged_encoders_update),
    "detached_max": (_attention_forward(True, False), _trainer_update),
    "mulsum_attention": (_attention_forward(False, True), _trainer_update),
}


def time_variants(scenario: str, S: int, names: list[str], rounds: int, updates: int) -> dict[str, list[float]]:
    """ms per update of each variant, one entry per round; the variants alternate within every round."""
    learner, memory = filled_learner(scenario, S)
    generators = [torch.Generator().manual_seed(s) for s in range(S)]
    active = torch.ones(S, dtype=torch.bool)
    batches = [memory.sample(BATCH, generators, [True] * S) for _ in range(updates)]

    def run(name: str, n: int) -> float:
        attention, update = VARIANTS[name]
        model_module.GraphAttentionLayer.forward = attention
        try:
            t0 = time.perf_counter()
            for batch in batches[:n]:
                update(learner, batch, active)
            return (time.perf_counter() - t0) / n * 1e3
        finally:
            model_module.GraphAttentionLayer.forward = _BASE_ATTENTION

    for name in names:  # warm-up
        run(name, max(1, updates // 4))
    times: dict[str, list[float]] = {name: [] for name in names}
    for _ in range(rounds):
        for name in names:
            times[name].append(run(name, updates))
    return times


def time_phases(scenario: str, S: int, updates: int) -> dict[str, float]:
    """Median ms per update of each phase of the trainer's update (the same operations, timed apart)."""
    learner, memory = filled_learner(scenario, S)
    generators = [torch.Generator().manual_seed(s) for s in range(S)]
    active = torch.ones(S, dtype=torch.bool)
    phases = ("sample", "q_forward_s", "q_forward_next", "env_model_forward", "backward", "adam")
    samples: dict[str, list[float]] = {p: [] for p in phases}
    for i in range(updates + 20):
        t = [time.perf_counter()]
        batch = memory.sample(BATCH, generators, [True] * S)
        t.append(time.perf_counter())
        q_sa = learner.q_net(batch["robot"], batch["humans"], batch["mask"]).gather(
            -1, batch["action"][..., None]).squeeze(-1)
        t.append(time.perf_counter())
        target = td_target(learner.q_net, batch, learner.step_discount, learner.cfg.double_dqn)
        t.append(time.perf_counter())
        m_loss = model_loss(learner.env_model, batch)
        t.append(time.perf_counter())
        learner.optimizer.zero_grad()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the expected gradient-layout warning (sg_dqn_nav.common.optim)
            ((((target - q_sa) ** 2).mean(-1) + m_loss) * active).sum().backward()
        t.append(time.perf_counter())
        learner.optimizer.step(active)
        t.append(time.perf_counter())
        if i >= 20:
            for p, a, b in zip(phases, t[:-1], t[1:]):
                samples[p].append((b - a) * 1e3)
    return {p: statistics.median(v) for p, v in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", choices=("simple", "complex"), default="simple")
    parser.add_argument("--seeds-counts", type=int, nargs="+", default=[1, 6])
    parser.add_argument("--variants", nargs="+", choices=sorted(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--updates", type=int, default=40, help="updates per variant and round")
    parser.add_argument("--split", action="store_true", help="time the phases of the trainer's update instead")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for S in args.seeds_counts:
        if args.split:
            phases = time_phases(args.scenario, S, 100)
            total = sum(phases.values())
            print(f"S={S} {args.scenario}: {total:.2f} ms per update; " + ", ".join(
                f"{p} {v:.2f} ({100 * v / total:.0f} %)" for p, v in phases.items()), flush=True)
            continue
        names = ["base"] + [v for v in args.variants if v != "base"]
        times = time_variants(args.scenario, S, names, args.rounds, args.updates)
        for name in names:
            ratio = statistics.median(a / b for a, b in zip(times[name], times["base"]))
            print(f"S={S} {args.scenario} {name}: median {statistics.median(times[name]):.2f} ms per update, "
                  f"{ratio:.3f}x base", flush=True)


if __name__ == "__main__":
    main()
