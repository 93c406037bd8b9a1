"""What counterfactual transitions (issue 41, ``TrainConfig.counterfactual_actions``) cost per minibatch update.

A replay memory filled by the trainer's own collection (SG-DQN, the first episodes' epsilon-greedy rollouts), then
the update of each variant, interleaved round by round on the same minibatches, one torch thread; the ratio to the
paper's update (K = 0) is the median of the per-round ratios (what survives the machine's speed swings).

    python benchmarks/bench_counterfactual.py --scenario simple --seeds 2 --rounds 5
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sg_dqn_nav.training.config import TrainConfig  # noqa: E402
from sg_dqn_nav.training.train import SeedGroupTrainer  # noqa: E402

VARIANTS = {"paper (K=0)": dict(counterfactual_actions=0),
            "K=5 top_q extra": dict(counterfactual_actions=5),
            "K=5 top_q joint": dict(counterfactual_actions=5, counterfactual_update="joint"),
            "K=81 extra": dict(counterfactual_actions=81)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="simple", choices=("simple", "complex"))
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--episodes", type=int, default=40, help="collected episodes per seed that fill the memory")
    ap.add_argument("--updates", type=int, default=50, help="updates per variant per round")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    torch.set_num_threads(1)
    seeds = [7 + 10 * i for i in range(args.seeds)]
    base = TrainConfig(scenario=args.scenario, parallel_envs=8)
    with tempfile.TemporaryDirectory() as tmp:
        outs = [Path(tmp) / f"seed_{s}" for s in seeds]
        filler = SeedGroupTrainer(base, seeds, outs, None, False, {})
        while filler.episodes_done < args.episodes:
            filler.collect_round(8)
            filler.episodes_done += 8
        memory = filler.memory
        trainers = {name: SeedGroupTrainer(dataclasses.replace(base, **v), seeds, outs, None, False, {})
                    for name, v in VARIANTS.items()}
    print(f"{args.scenario}, {args.seeds} seeds, memory {memory.size} transitions, batch {base.batch_size}, "
          f"{args.updates} updates per variant per round, {args.rounds} rounds")
    active = torch.ones(len(seeds), dtype=torch.bool)
    generator = torch.Generator().manual_seed(0)
    times: dict[str, list[float]] = {name: [] for name in VARIANTS}
    for _ in range(args.rounds):
        batches = []
        for _ in range(args.updates):
            batches.append(memory.sample(base.batch_size, [generator] * len(seeds), [True] * len(seeds)))
        for name, trainer in trainers.items():
            memory.invalidate_target_q()
            memory.sync_target_q(trainer.learner)
            t0 = time.perf_counter()
            for batch in batches:
                trainer.learner.update(batch, active)
            times[name].append((time.perf_counter() - t0) / args.updates)
    paper = times["paper (K=0)"]
    print(f"{'variant':<18} {'ms/update':>10} {'ratio':>6}")
    for name, t in times.items():
        ratio = statistics.median(a / b for a, b in zip(t, paper))
        print(f"{name:<18} {1e3 * statistics.median(t):>10.2f} {ratio:>6.2f}")


if __name__ == "__main__":
    main()
