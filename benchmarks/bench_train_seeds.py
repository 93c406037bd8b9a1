"""Training throughput for S seeds in one process (seed-stacked networks), S = 1, 2, 4, 6 by default.

Each configuration trains the same first EPISODES episodes per seed in a fresh process (one torch thread),
one after the other, and reports episodes per minute per seed and for the group, with the split between
collection and minibatch updates; the ratio to S = 1 is what transfers between machines (speeds move 3-5x
between sessions here). With ``--against REV`` each S also trains with the trainer of git revision REV (a
temporary worktree), alternating with this tree, and the ratio is printed: how a change moved the training speed.

    python benchmarks/bench_train_seeds.py [--policy sg_dqn] [--scenario simple] [--episodes 200]
                                           [--seeds-counts 1 2 4 6]
    python benchmarks/bench_train_seeds.py --processes 2  # S > 1 as concurrent groups, one per core
    python benchmarks/bench_train_seeds.py --updates      # one minibatch update alone, per S, interleaved
    python benchmarks/bench_train_seeds.py --policy mp_rgl --seeds-counts 6 --episodes 20 --against HEAD~1
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from sg_dqn_nav.common.registry import LEARNED_POLICIES  # noqa: E402
PAPER_SEEDS = [7, 17, 27, 37, 47, 57, 67, 77]

CHILD = r"""
import json, sys, time, tempfile
from pathlib import Path
import torch
torch.set_num_threads(1)
sys.path.insert(0, sys.argv[1])
from sg_dqn_nav.training.train import policy_train_config, train_seeds
scenario, episodes, seeds, policy = sys.argv[2], int(sys.argv[3]), json.loads(sys.argv[4]), sys.argv[5]
cfg = policy_train_config(policy, scenario, seeds[0], dict(val_interval=episodes, val_cases=10,
                          target_update_episodes=min(500, episodes)), episodes)
timings = {}
with tempfile.TemporaryDirectory() as tmp:
    t0 = time.perf_counter()
    train_seeds(cfg, seeds, [Path(tmp) / f"seed_{s}" for s in seeds], progress=False, timings=timings)
    timings["total_s"] = time.perf_counter() - t0
print("RESULT " + json.dumps(timings))
"""


UPDATE_CHILD = r"""
import json, sys, time
import torch
torch.set_num_threads(1)
sys.path.insert(0, sys.argv[1] + "/benchmarks")
from bench_update_variants import filled_learner  # 5000 random transitions per seed, target values cached
scenario, S = sys.argv[2], int(sys.argv[3])
learner, memory = filled_learner(scenario, S)
gens = [torch.Generator().manual_seed(s) for s in range(S)]
active = torch.ones(S, dtype=torch.bool)
def one():
    learner.update(memory.sample(100, gens, [True] * S), active)
for _ in range(20):
    one()
t0 = time.perf_counter()
for _ in range(200):
    one()
print("RESULT " + json.dumps({"update_ms": (time.perf_counter() - t0) / 200 * 1e3}))
"""


def _child_result(returncode: int, stdout: str, stderr: str, label: str) -> dict:
    """The JSON a benchmark child printed on its last "RESULT " line; exits with its stderr if it failed."""
    lines = [line for line in stdout.splitlines() if line.startswith("RESULT ")]
    if returncode != 0 or not lines:
        raise SystemExit(f"{label} failed:\n{stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def bench_updates(S: int, scenario: str) -> float:
    out = subprocess.run([sys.executable, "-c", UPDATE_CHILD, str(REPO), scenario, str(S)], capture_output=True,
                         text=True, cwd=REPO, env=dict(os.environ, OMP_NUM_THREADS="1"))
    return _child_result(out.returncode, out.stdout, out.stderr, f"S={S}")["update_ms"]


def _child(seeds: list[int], scenario: str, episodes: int, policy: str, repo: Path = REPO) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CHILD, str(repo), scenario, str(episodes), json.dumps(seeds),
                             policy], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=repo,
                            env=dict(os.environ, OMP_NUM_THREADS="1"))


def run(S: int, scenario: str, episodes: int, policy: str, processes: int = 1, repo: Path = REPO) -> dict:
    """Train the first S paper seeds, split over `processes` concurrent processes (seed groups as even as
    possible, consecutive seeds together as `sweep --seeds-per-group` makes them). With one process total_s is
    its training time; with several it is the wall time from their launch until the last one ends, so it also
    holds their start-up (imports, about 2-3 s here): a slightly pessimistic ratio to one seed."""
    seeds, size = PAPER_SEEDS[:S], -(-S // processes)
    groups = [seeds[i:i + size] for i in range(0, S, size)]
    t0 = time.perf_counter()
    children = [_child(g, scenario, episodes, policy, repo) for g in groups]
    results = []
    for g, child in zip(groups, children):
        stdout, stderr = child.communicate()
        results.append(_child_result(child.returncode, stdout, stderr, f"seeds {g}"))
    wall = time.perf_counter() - t0
    if processes == 1:
        return results[0]
    # Per-phase times of concurrent processes are not additive in wall time: report the slowest process's.
    slowest = max(results, key=lambda r: r["total_s"])
    return dict(slowest, total_s=wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default="sg_dqn", choices=LEARNED_POLICIES,
                        help="the learned policy trained (default sg_dqn; --updates times SG-DQN's update only)")
    parser.add_argument("--scenario", default="simple", choices=("simple", "complex"))
    parser.add_argument("--episodes", type=int, default=200, help="episodes per seed (default 200)")
    parser.add_argument("--seeds-counts", type=int, nargs="+", default=[1, 2, 4, 6])
    parser.add_argument("--processes", type=int, default=1,
                        help="split each S > 1 over this many concurrent processes, one per core (what "
                             "`sweep --seeds-per-group` does; S = 1 always runs alone); default 1")
    parser.add_argument("--updates", action="store_true",
                        help="time one minibatch update (batch 100 per seed) instead, 3 interleaved rounds, median")
    parser.add_argument("--against", default=None, metavar="REV",
                        help="also train each S with git revision REV's trainer (a temporary worktree), alternating "
                             "with this tree, and print the time ratio")
    args = parser.parse_args()
    if args.against is not None:
        return compare_revision(args)
    if args.processes < 1 or args.processes > (os.cpu_count() or 1):
        parser.error(f"--processes must be 1..{os.cpu_count()} (one single-threaded process per core)")
    if args.updates:
        times: dict[int, list[float]] = {S: [] for S in args.seeds_counts}
        for _ in range(3):
            for S in args.seeds_counts:
                times[S].append(bench_updates(S, args.scenario))
        print(f"machine: {platform.machine()} cpus={os.cpu_count()}; {args.scenario}, one update, 1 thread")
        print("| seeds S | update (ms), median of 3 | vs one seed |")
        print("|---|---|---|")
        one_ms = sorted(times[args.seeds_counts[0]])[1]
        for S, ts in times.items():
            print(f"| {S} | {sorted(ts)[1]:.2f} | {sorted(ts)[1] / one_ms:.2f}x |")
        return
    print(f"machine: {platform.machine()} {platform.processor() or ''} cpus={os.cpu_count()}; {args.policy}, scenario "
          f"{args.scenario}, first {args.episodes} episodes per seed, parallel_envs 4, 1 thread per process, "
          f"S > 1 split over {args.processes} concurrent process(es)", flush=True)
    rows = []
    for S in args.seeds_counts:
        t = run(S, args.scenario, args.episodes, args.policy, 1 if S == 1 else min(args.processes, S))
        work = t["collect_s"] + t["update_s"]
        per_seed = args.episodes / (t["total_s"] / 60)
        rows.append((S, t, per_seed))
        print(f"S={S}: {t['total_s']:.1f} s total ({t['collect_s']:.1f} collection, {t['update_s']:.1f} updates, "
              f"{t['validate_s']:.1f} validation); {per_seed:.1f} episodes/min per seed, "
              f"{per_seed * S:.1f} for the group; updates {100 * t['update_s'] / max(work, 1e-9):.0f} % of "
              f"collection + updates", flush=True)
    one = next((t for S, t, _ in rows if S == 1), None)
    if one is not None:
        print("\n| seeds S | wall time (s) | vs one seed | episodes/min per seed | group episodes/min | "
              "collection (s) | updates (s) |")
        print("|---|---|---|---|---|---|---|")
        for S, t, per_seed in rows:
            print(f"| {S} | {t['total_s']:.1f} | {t['total_s'] / one['total_s']:.2f}x | {per_seed:.1f} | "
                  f"{per_seed * S:.1f} | {t['collect_s']:.1f} | {t['update_s']:.1f} |")


def compare_revision(args: argparse.Namespace) -> None:
    """Each S trained by REV's trainer and by this tree's, one after the other, the same episodes and seeds."""
    print(f"machine: {platform.machine()} {platform.processor() or ''} cpus={os.cpu_count()}; {args.policy}, "
          f"{args.scenario}, first {args.episodes} episodes per seed, one process, 1 thread; {args.against} "
          "against this tree", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        rev = Path(tmp) / "rev"
        made = subprocess.run(["git", "worktree", "add", "--detach", str(rev), args.against], cwd=REPO,
                              capture_output=True, text=True)
        if made.returncode != 0:
            raise SystemExit(f"git worktree add {args.against} failed: {made.stderr.strip()}")
        try:
            print(f"| seeds S | {args.against} (s) | this tree (s) | this tree's speed-up |")
            print("|---|---|---|---|")
            for S in args.seeds_counts:
                before = run(S, args.scenario, args.episodes, args.policy, repo=rev)["total_s"]
                after = run(S, args.scenario, args.episodes, args.policy)["total_s"]
                print(f"| {S} | {before:.1f} | {after:.1f} | {before / after:.2f}x |", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(rev)], cwd=REPO, capture_output=True)


if __name__ == "__main__":
    main()
