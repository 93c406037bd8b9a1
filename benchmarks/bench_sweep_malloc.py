"""What Dask's ``MALLOC_TRIM_THRESHOLD_=65536`` costs a training run inside a sweep worker.

Dask's nanny starts every worker with that variable (``distributed.nanny.pre-spawn-environ``); in glibc it also
freezes the mmap threshold at 128 KiB, so the tensors of a minibatch update above it become fresh mmaps that
page-fault. ``sg-dqn-nav sweep`` drops it for its local cluster (``sweep._workers_malloc_like_a_plain_process``).
This trains the same first EPISODES episodes of S seeds in a fresh process, in a thread as a Dask worker runs a
task, with the variable and without, alternating, and prints wall, user and kernel time and minor page faults.

    python benchmarks/bench_sweep_malloc.py [--policy dueling_dqn] [--episodes 30] [--seeds 6] [--repeats 1]
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))
from bench_train_seeds import _child_result  # noqa: E402
from sg_dqn_nav.common.registry import LEARNED_POLICIES  # noqa: E402

CHILD = r"""
import json, resource, sys, tempfile, threading, time
from pathlib import Path
import torch
torch.set_num_threads(1)
sys.path.insert(0, sys.argv[1])
from sg_dqn_nav.training.train import policy_train_config, train_seeds
policy, scenario, episodes, S = sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
seeds = [7, 17, 27, 37, 47, 57, 67, 77][:S]
cfg = policy_train_config(policy, scenario, seeds[0], dict(val_interval=episodes, val_cases=10,
                          target_update_episodes=min(500, episodes)), episodes)
def run():
    with tempfile.TemporaryDirectory() as tmp:
        train_seeds(cfg, seeds, [Path(tmp) / f"seed_{s}" for s in seeds], progress=False)
r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
worker = threading.Thread(target=run)  # a Dask worker runs its task in a thread: glibc gives it its own arena
worker.start()
worker.join()
r1 = resource.getrusage(resource.RUSAGE_SELF)
print("RESULT " + json.dumps(dict(wall_s=time.perf_counter() - t0, user_s=r1.ru_utime - r0.ru_utime,
                                  sys_s=r1.ru_stime - r0.ru_stime, minor_faults=r1.ru_minflt - r0.ru_minflt)))
"""


def run_child(args: argparse.Namespace, trim: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    if trim is not None:
        env["MALLOC_TRIM_THRESHOLD_"] = trim
    proc = subprocess.run([sys.executable, "-c", CHILD, str(REPO), args.policy, args.scenario, str(args.episodes),
                           str(args.seeds)], env=env, capture_output=True, text=True)
    return _child_result(proc.returncode, proc.stdout, proc.stderr, f"MALLOC_TRIM_THRESHOLD_={trim}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", default="dueling_dqn", choices=LEARNED_POLICIES)
    parser.add_argument("--scenario", default="simple", choices=("simple", "complex"))
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; {args.policy} {args.scenario}, "
          f"{args.seeds} seeds, {args.episodes} episodes, in a thread of a fresh process")
    results: dict[str, list[dict]] = {"dask (65536)": [], "plain": []}
    for _ in range(args.repeats):
        results["dask (65536)"].append(run_child(args, "65536"))
        results["plain"].append(run_child(args, None))
    print("| MALLOC_TRIM_THRESHOLD_ | wall (s) | user (s) | kernel (s) | minor page faults |")
    print("|---|---|---|---|---|")
    for name, runs in results.items():
        mean = {k: sum(r[k] for r in runs) / len(runs) for k in runs[0]}
        print(f"| {name} | {mean['wall_s']:.1f} | {mean['user_s']:.1f} | {mean['sys_s']:.1f} | "
              f"{mean['minor_faults']:,.0f} |")
    wall = [sum(r["wall_s"] for r in results[k]) for k in results]
    cpu = [sum(r["user_s"] + r["sys_s"] for r in results[k]) for k in results]
    print(f"with Dask's setting: {wall[0] / wall[1]:.2f}x the wall time, {cpu[0] / cpu[1]:.2f}x the CPU time")


if __name__ == "__main__":
    main()
