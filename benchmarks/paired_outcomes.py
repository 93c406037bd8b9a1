"""Paired comparison of two `sg-dqn-nav table --json-dir` outputs on the same cases.

For every (policy, scenario) present in both folders: success in each and how many cases changed
outcome (e.g. success -> collision), which says how much a simulator or model change moved a row
beyond what two independent samples would show.

    python benchmarks/paired_outcomes.py outputs/oldsim outputs/fidelity
"""
from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path, help="--json-dir of the first table")
    parser.add_argument("after", type=Path, help="--json-dir of the second table")
    args = parser.parse_args()
    print("| policy | scenario | cases | success before | success after | cases with another outcome | changes |")
    print("|---|---|---|---|---|---|---|")
    for path in sorted(args.before.glob("*.json")):
        other = args.after / path.name
        if not other.exists():
            continue
        a, b = json.loads(path.read_text()), json.loads(other.read_text())
        ea = {e["case_id"]: e["outcome"] for e in a["episodes"]}
        eb = {e["case_id"]: e["outcome"] for e in b["episodes"]}
        common = sorted(set(ea) & set(eb))
        moves = Counter(f"{ea[c]}->{eb[c]}" for c in common if ea[c] != eb[c])
        print(f"| {a['policy']} | {a['scenario']} | {len(common)} | {a['success']:.3f} | {b['success']:.3f} | "
              f"{sum(moves.values())} | {', '.join(f'{k} {v}' for k, v in sorted(moves.items())) or '-'} |")


if __name__ == "__main__":
    main()
