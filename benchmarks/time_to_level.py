"""Episodes and wall time until validation success first reaches a level and stays there at the next validation
(issue 41's measure), per run and per group, and the validation curves against wall time.

Each run folder is a training output or its archive (``val_log.json``, whose entries carry the run's wall time
``wall_time_s`` and its processes' CPU time ``cpu_time_s`` since 2026-12-25; an older run's wall times are read from
its ``train_log.csv``); the groups are compared side by side
only if they trained on the same machine at the same time. ``--clock cpu`` compares CPU time, which is what survives
runs that shared the cores unevenly (one finishing early, others at another priority).

    python benchmarks/time_to_level.py --level 0.99 \
        --group paper runs/paper_loop_v250_simple/seed_{17,27} \
        --group counterfactual runs/cf_k5_lr1e-3_u20_simple/seed_{17,27} --plot docs/figures/time_to_level_simple.png
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from sg_dqn_nav.tools.curves import read_train_log  # noqa: E402


CLOCKS = {"wall": "wall_time_s", "cpu": "cpu_time_s"}


def read_run(folder: Path, clock: str = "wall") -> tuple[list[dict], dict[int, float]]:
    """(validation log, the run's clock in s at each validation point) of a run folder; ``clock`` 'wall' or 'cpu'.
    The validation log carries the clocks since 2026-12-25 (an archive has them too); an older run's are read from
    its ``train_log.csv`` (NaN where it has none: CPU time was not logged before)."""
    val = json.loads((folder / "val_log.json").read_text())
    column = CLOCKS[clock]
    if any(column in v for v in val):  # (an archive's episode-0 entry may have none: no training row before it)
        return val, {int(v["episode"]): float(v[column]) for v in val if column in v}
    log = folder / "train_log.csv"
    if not log.exists():  # an archive of an older run: its validation points without their times (shown as nan)
        return val, {}
    return val, {int(row["episode"]): row.get(column, math.nan) for row in read_train_log(log)}


def archive_run(folder: Path, dest: Path) -> Path:
    """Write a run folder's validation log, each entry with both clocks (``wall_time_s``, ``cpu_time_s``: its own
    or its training log's row of that episode), and its config.json into ``dest/<run>/<seed folder>``, so that
    the measure reruns from the archive alone; returns that folder."""
    read = {name: read_run(folder, name) for name in CLOCKS}
    val, clocks = read["wall"][0], {name: clock for name, (_, clock) in read.items()}
    for entry in val:
        for name, column in CLOCKS.items():
            if int(entry["episode"]) in clocks[name]:
                entry[column] = clocks[name][int(entry["episode"])]
    target = dest / folder.resolve().parent.name / folder.name
    target.mkdir(parents=True, exist_ok=True)
    (target / "val_log.json").write_text(json.dumps(val, indent=1))
    if (folder / "config.json").exists():
        (target / "config.json").write_text((folder / "config.json").read_text())
    return target


def time_to_level(val: list[dict], wall: dict[int, float], level: float) -> tuple[int, float] | None:
    """(episode, wall s) of the first validation at or above ``level`` whose next validation is too; None if none."""
    points = sorted(val, key=lambda v: v["episode"])
    for here, after in zip(points, points[1:]):
        if here["success"] >= level and after["success"] >= level:
            return here["episode"], wall.get(here["episode"], math.nan)
    return None


def print_curves(groups: dict[str, dict[str, tuple[list[dict], dict[int, float]]]]) -> None:
    """Every validation point of every run (success / nav. time s), episodes as rows; blank where a run stopped."""
    logs = {(name, folder): {int(v["episode"]): v for v in val}
            for name, runs in groups.items() for folder, (val, _) in runs.items()}
    episodes = sorted(set().union(*logs.values()))
    print()
    print("| episode | " + " | ".join(f"{name} {Path(folder).name}" for name, folder in logs) + " |")
    print("|" + "---|" * (1 + len(logs)))
    for ep in episodes:
        cells = [f"{log[ep]['success']:.2f} / {log[ep]['nav_time']:.2f}" if ep in log else "" for log in logs.values()]
        print(f"| {ep} | " + " | ".join(cells) + " |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--level", type=float, required=True, help="validation success to reach (0.99 simple, 0.98 complex)")
    p.add_argument("--group", nargs="+", action="append", required=True, metavar=("NAME", "RUN"),
                   help="a name and its run folders; repeatable")
    p.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                   help="wall clock of the run, or the CPU time of its processes (default wall)")
    p.add_argument("--curves", action="store_true",
                   help="also print every validation point: each run's success / nav. time, episodes as rows")
    p.add_argument("--plot", type=Path, help="write validation success and navigation time against wall time here")
    p.add_argument("--every", type=int, default=None, metavar="EPISODES",
                   help="read only the validation points at multiples of this (e.g. 500, the interval of runs that "
                        "validated less often: the measure depends on it)")
    p.add_argument("--archive", type=Path, metavar="DIR",
                   help="also write each run's validation log with both clocks and its config into DIR/<run>/<seed>")
    args = p.parse_args()
    groups = {}
    for name, *folders in args.group:
        if not folders:
            raise SystemExit(f"--group {name}: give its run folders")
        groups[name] = {}
        for folder in folders:
            val, clock = read_run(Path(folder), args.clock)
            if args.every:
                val = [v for v in val if int(v["episode"]) % args.every == 0]
            groups[name][folder] = (val, clock)
            if args.archive:
                print(f"archived {archive_run(Path(folder), args.archive)}")
    print(f"| group | run | episodes reached | reached {args.level} at episode | {args.clock} time (min) |")
    print("|---|---|---|---|---|")
    means = {}
    for name, runs in groups.items():
        reached = []
        for folder, (val, wall) in runs.items():
            hit = time_to_level(val, wall, args.level)
            last = max(v["episode"] for v in val)
            reached.append(hit)
            cell = f"{hit[0]} | {hit[1] / 60:.1f}" if hit else "not yet | -"
            print(f"| {name} | {folder} | {last} | {cell} |")
        if all(reached):
            means[name] = (sum(h[0] for h in reached) / len(reached), sum(h[1] for h in reached) / len(reached))
            print(f"| {name} | mean | | {means[name][0]:.0f} | {means[name][1] / 60:.1f} |")
    first = next(iter(groups))
    for name in list(means)[1:] if first in means else []:
        print(f"\n{first} / {name}: {means[first][0] / means[name][0]:.2f}x the episodes, "
              f"{means[first][1] / means[name][1]:.2f}x the {args.clock} time")
    if args.curves:
        print_curves(groups)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        lowest = 0.5  # the success axis starts at 0.5 unless a run sits below it (a collapsed seed must show)
        for (name, runs), color in zip(groups.items(), ("tab:gray", "tab:red", "tab:blue", "tab:green")):
            for k, (val, wall) in enumerate(runs.values()):
                points = [v for v in sorted(val, key=lambda v: v["episode"]) if v["episode"] in wall]
                minutes = [wall[v["episode"]] / 60 for v in points]
                label = name if k == 0 else None
                top.plot(minutes, [v["success"] for v in points], color=color, marker=".", label=label)
                lowest = min([lowest] + [v["success"] for v in points])
                bottom.plot(minutes, [v["nav_time"] for v in points], color=color, marker=".", label=label)
        top.axhline(args.level, color="black", lw=0.8, ls="--")
        top.set_ylabel("validation success")
        top.set_ylim(max(0.0, lowest - 0.02), 1.005)
        bottom.set_ylabel("navigation time (s)")
        bottom.set_xlabel(f"{args.clock} time of the run (min)")
        top.legend()
        fig.tight_layout()
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=120)
        print(f"figure: {args.plot}")


if __name__ == "__main__":
    main()
