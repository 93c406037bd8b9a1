"""Simulator throughput: env-steps per second with random actions on one core.

    . scripts/env.sh && python benchmarks/bench_sim.py [--seconds 5] [--batch 32 128]

Single-episode ``CrowdSim`` and ``BatchCrowdSim`` on the simple (5 humans) and complex (10 humans)
scenarios. Episodes that end are reset to the next train case id, so the crowd keeps moving; the
reset cost is included. A batch step of B running episodes counts B env-steps.
"""
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from crowd_sim_node.config import SimConfig  # noqa: E402
from crowd_sim_node.env import BatchCrowdSim, CrowdSim  # noqa: E402

PHASE = "train"


def _action_pool(batch: int, n: int = 1024, seed: int = 0) -> np.ndarray:
    """(n, batch, 2) random velocities, uniform in the disc of radius v_pref = 1 m/s."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0, 2 * np.pi, (n, batch))
    speed = np.sqrt(rng.random((n, batch)))
    return np.stack([speed * np.cos(angle), speed * np.sin(angle)], -1)


def bench_single(cfg: SimConfig, seconds: float) -> tuple[float, int]:
    """(env-steps/s, episodes finished) for one CrowdSim."""
    sim = CrowdSim(cfg)
    pool = _action_pool(1)[:, 0]
    case = 0
    sim.reset(PHASE, case)
    steps = episodes = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for k in range(256):  # check the clock every 256 steps
            if sim.step(pool[(steps + k) % len(pool)]).done:
                case += 1
                episodes += 1
                sim.reset(PHASE, case)
        steps += 256
        now = time.perf_counter()
        if now >= deadline:
            return steps / (now - t0), episodes


def bench_batch(cfg: SimConfig, batch: int, seconds: float) -> tuple[float, int]:
    """(env-steps/s, episodes finished) for a BatchCrowdSim; only running episodes are counted."""
    sim = BatchCrowdSim(cfg, batch)
    pool = _action_pool(batch)
    sim.reset(PHASE, list(range(batch)))
    case = batch
    steps = episodes = it = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(8):
            live = int((~sim.done).sum())
            _, _, done, _ = sim.step(pool[it % len(pool)])
            steps += live
            it += 1
            for b in np.flatnonzero(done):
                sim.reset_episode(int(b), PHASE, case)
                case += 1
                episodes += 1
        now = time.perf_counter()
        if now >= deadline:
            return steps / (now - t0), episodes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="seconds per measurement (default 5)")
    parser.add_argument("--batch", type=int, nargs="+", default=[32, 128], help="batch sizes (default 32 128)")
    parser.add_argument("--scenario", nargs="+", default=["simple", "complex"], choices=["simple", "complex"])
    args = parser.parse_args(argv)
    if args.seconds <= 0 or any(b < 1 for b in args.batch):
        parser.error("--seconds must be > 0 and batch sizes >= 1")

    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(f"machine: {platform.platform()} | {platform.processor() or platform.machine()} | "
          f"cpu_count {os.cpu_count()} (usable {affinity}) | python {platform.python_version()} | "
          f"numpy {np.__version__} | one process, 1 BLAS/OMP thread | {args.seconds:g} s per measurement")
    header = f"| {'scenario':<8} | {'humans':>6} | {'simulator':<19} | {'env-steps/s':>11} | {'episodes':>8} |"
    print("+" + "-" * (len(header) - 2) + "+")
    print(header)
    print("+" + "-" * (len(header) - 2) + "+")
    for scenario in args.scenario:
        cfg = SimConfig.for_scenario(scenario)
        runs = [("CrowdSim", lambda cfg=cfg: bench_single(cfg, args.seconds))]
        runs += [(f"BatchCrowdSim B={b}", lambda b=b, cfg=cfg: bench_batch(cfg, b, args.seconds)) for b in args.batch]
        for name, fn in runs:
            rate, episodes = fn()
            print(f"| {scenario:<8} | {cfg.human_num:>6} | {name:<19} | {rate:>11,.0f} | {episodes:>8} |",
                  flush=True)
    print("+" + "-" * (len(header) - 2) + "+")
    return 0


if __name__ == "__main__":
    sys.exit(main())
