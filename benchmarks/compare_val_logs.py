"""Validation curves of two groups of runs side by side: success and navigation time at every validation point.

Each group is a list of run folders (each with the ``val_log.json`` that training writes every 500 episodes);
the table gives, per episode, every run's success / nav. time and each group's mean, and the last line the means
over the episodes both groups reached.

    python benchmarks/compare_val_logs.py --a results/runs/sg_dqn_simple_seeds17-47_2026-12-18/seed_{17,27} \
        --b results/runs/sg_dqn_simple_reference/sg_dqn_simple/seed_{17,27} --names goal reference
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path


def read(folder: str) -> dict[int, dict]:
    path = Path(folder) / "val_log.json"
    if not path.exists():
        raise SystemExit(f"{path} does not exist (a training run folder has a val_log.json)")
    return {int(v["episode"]): v for v in json.loads(path.read_text())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--a", nargs="+", required=True, help="run folders of group A")
    p.add_argument("--b", nargs="+", required=True, help="run folders of group B")
    p.add_argument("--names", nargs=2, default=("A", "B"))
    args = p.parse_args()
    groups = [[read(f) for f in args.a], [read(f) for f in args.b]]
    episodes = sorted(set.intersection(*[set(log) for group in groups for log in group]))
    if not episodes:
        raise SystemExit("the runs share no validation episode")
    head = " | ".join(f"{name} {Path(f).name}" for name, folders in zip(args.names, (args.a, args.b))
                      for f in folders)
    print(f"| episode | {head} | {args.names[0]} mean | {args.names[1]} mean |")
    print("|" + "---|" * (3 + len(args.a) + len(args.b)))
    sums = [[0.0, 0.0], [0.0, 0.0]]
    for ep in episodes:
        cells, means = [], []
        for g, group in enumerate(groups):
            cells += [f"{log[ep]['success']:.2f} / {log[ep]['nav_time']:.2f}" for log in group]
            s = sum(log[ep]["success"] for log in group) / len(group)
            t = sum(log[ep]["nav_time"] for log in group) / len(group)
            means.append(f"{s:.3f} / {t:.2f}")
            sums[g][0] += s
            sums[g][1] += t
        print(f"| {ep} | " + " | ".join(cells + means) + " |")
    n = len(episodes)
    print(f"mean over episodes {episodes[0]}..{episodes[-1]} (success / nav. time s): "
          + ", ".join(f"{name} {s / n:.3f} / {t / n:.2f}" for name, (s, t) in zip(args.names, sums)))


if __name__ == "__main__":
    main()
