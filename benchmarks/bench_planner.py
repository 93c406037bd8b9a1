"""Planner decision latency (p50 / p99, one torch thread) on the reference decision states.

    . scripts/env.sh && python benchmarks/bench_planner.py [--model PATH] [--repeats 3]

Uses ``shared/reference/decision_states/ref_states_h{5,10}.npz`` (the states the reference code was timed
on: 20 warm-up, 300 timed decisions each) and, for 50 humans, the 10-human states plus 40 more humans
drawn around the robot. Times ``SGDQNPolicy.predict`` (world-frame state in, velocity out: the frame
transform, planning and the action lookup) for d = 0 and d = 1, k = 10. Latency does not depend on the
weights, so without --model an untrained network of the shipped sizes is used.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from crowd_sim_node.config import SimConfig  # noqa: E402
from crowd_sim_node.reference_data import require_reference_dir  # noqa: E402
from sg_dqn_nav.methods.sg_dqn.networks import DuelingQNetwork, EnvironmentModel  # noqa: E402
from sg_dqn_nav.methods.sg_dqn.policy import Checkpoint, SGDQNPolicy, load_checkpoint  # noqa: E402


def shared_dir() -> Path:
    try:
        return require_reference_dir("decision_states").parents[1]
    except FileNotFoundError as exc:
        raise SystemExit(str(exc)) from None


def load_states(n_humans: int) -> tuple[np.ndarray, np.ndarray]:
    base = 5 if n_humans == 5 else 10
    data = np.load(shared_dir() / "reference" / "decision_states" / f"ref_states_h{base}.npz")
    robot, humans = data["robot"][:, 0, :], data["humans"]
    if n_humans > base:
        rng = np.random.default_rng(0)
        extra = np.zeros((humans.shape[0], n_humans - base, 5))
        extra[..., 0:2] = rng.uniform(-5, 5, extra[..., 0:2].shape)
        extra[..., 2:4] = rng.uniform(-1, 1, extra[..., 2:4].shape)
        extra[..., 4] = 0.3
        humans = np.concatenate([humans, extra], axis=1)
    return robot, humans


def time_policy(policy: SGDQNPolicy, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
    for i in range(20):
        policy.predict(robot[i], humans[i])
    out = []
    for i in range(20, 320):
        t0 = time.perf_counter()
        policy.predict(robot[i], humans[i])
        out.append((time.perf_counter() - t0) * 1e3)
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=None, help="checkpoint (default: untrained network of the same sizes)")
    parser.add_argument("--repeats", type=int, default=3, help="repeat each measurement, report the median run")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.model:
        ck = load_checkpoint(args.model)
    else:
        torch.manual_seed(0)
        q, m = DuelingQNetwork(), EnvironmentModel()
        q.eval(), m.eval()
        ck = Checkpoint(q, m, SimConfig(), q.cfg, {})
    print(f"machine: {platform.machine()} {platform.processor() or ''} cpus={os.cpu_count()} "
          f"python {platform.python_version()} torch {torch.__version__}, 1 thread")
    print("| humans | d | k | p50 (ms) | p99 (ms) |")
    print("|---|---|---|---|---|")
    for n in (5, 10, 50):
        robot, humans = load_states(n)
        for depth, width in ((0, 10), (1, 10)):
            policy = SGDQNPolicy(ck, depth=depth, width=width)
            runs = [time_policy(policy, robot, humans) for _ in range(args.repeats)]
            p50s = [np.percentile(r, 50) for r in runs]
            best = runs[int(np.argsort(p50s)[len(p50s) // 2])]
            print(f"| {n} | {depth} | {width} | {np.percentile(best, 50):.3f} | {np.percentile(best, 99):.3f} |",
                  flush=True)


if __name__ == "__main__":
    main()
