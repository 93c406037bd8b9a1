"""Archive one seed of a `sg-dqn-nav train` run (not a sweep: those have `sg-dqn-nav archive`) for committing, in the
layout `scripts/six_seed_tables.sh` and `scripts/evaluate_seeds.sh` read: config.json, val_log.json,
training_curves.png, train_curve.csv (the 100-episode means every 100 episodes instead of the 1.3 MB log), the
selected checkpoint as selected_ckpt_<episode>.pt and test_metrics.json (the `evaluate --json` file without its
per-episode records, plus the selection's episode and validation and how the run was trained).

Usage: python scripts/archive_train_seed.py RUN_SEED_DIR SELECT_JSON TEST_JSON DEST [--trained-with TEXT]
  RUN_SEED_DIR  the seed's training folder (runs/<name>/seed_<N>, or runs/<name> for a one-seed run)
  SELECT_JSON   `sg-dqn-nav select RUN_SEED_DIR --json ...`
  TEST_JSON     `sg-dqn-nav evaluate --model <the selected checkpoint> --seed N --cases 1000 --first-case 0 --json ...`
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from sg_dqn_nav.training.sweep import archive_seed  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("select", type=Path)
    parser.add_argument("test", type=Path)
    parser.add_argument("dest", type=Path)
    parser.add_argument("--trained-with", default=None, help="the training command, recorded in test_metrics.json")
    args = parser.parse_args()
    selection, result = json.loads(args.select.read_text()), json.loads(args.test.read_text())
    chosen = Path(selection["selected"])
    if chosen.parent.resolve() != args.run.resolve():
        raise SystemExit(f"{args.select} selected {chosen}, which is not a checkpoint of {args.run}")
    if result.get("phase") != "test" or result.get("first_case") != 0:
        raise SystemExit(f"{args.test} is not a test-case evaluation from case 0")
    result.update(selected_episode=selection["selected_episode"], val=selection["val"],
                  selection={k: selection[k] for k in ("val_cases", "top", "min_episode")},
                  trained_with=args.trained_with)
    archive_seed(args.run, chosen, result, args.dest)
    print(f"archived {args.run} (episode {selection['selected_episode']}) in {args.dest}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
