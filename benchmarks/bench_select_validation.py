"""`select`'s batched validation of a checkpoint: the lookahead in chunks against the whole batch in one call.

For the shipped models of the value baselines (and any checkpoint given), validation cases 0..N-1 with
``sg_dqn_nav.training.selection.LOOKAHEAD_CANDIDATES_PER_CALL`` at its default and at "everything in one call",
interleaved round by round in one process, one torch thread; prints wall, user and system time and the
page faults of each, and checks that both give the same metrics.

    python benchmarks/bench_select_validation.py [--cases 100] [--rounds 3] [--models PATH ...]
"""
from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import sg_dqn_nav.training.selection as selection  # noqa: E402

DEFAULT_MODELS = [REPO / "sg_dqn_nav/models" / f"{p}_complex.pt" for p in ("lm_sarl", "mp_rgl")]


def timed(path: Path, cases: int, per_call: int) -> tuple[dict, float, float, float, int]:
    selection.LOOKAHEAD_CANDIDATES_PER_CALL = per_call
    r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    metrics = selection.validate_checkpoint(path, cases)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return (metrics, time.perf_counter() - t0, r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime,
            r1.ru_minflt - r0.ru_minflt)


def comparable(metrics: dict) -> dict:
    """The metrics without run_time_ms (NaN for batched validation, so never equal to itself)."""
    return {k: v for k, v in metrics.items() if k != "run_time_ms"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=100)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--models", type=Path, nargs="+", default=DEFAULT_MODELS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    default = selection.LOOKAHEAD_CANDIDATES_PER_CALL
    settings = {"chunked": default, "one call": 10 ** 9}
    for path in args.models:
        runs: dict[str, list] = {name: [] for name in settings}
        for _ in range(args.rounds):
            for name, per_call in settings.items():
                runs[name].append(timed(path, args.cases, per_call))
        selection.LOOKAHEAD_CANDIDATES_PER_CALL = default
        same = all(comparable(r[0]) == comparable(runs["chunked"][0][0]) for rs in runs.values() for r in rs)
        ratio = statistics.median(b[1] / a[1] for a, b in zip(runs["chunked"], runs["one call"]))
        print(f"{path.name}, val cases 0..{args.cases - 1}: same metrics {same}; one call / chunked = {ratio:.2f}x")
        for name, rs in runs.items():
            print(f"  {name:9s}: wall {statistics.median(r[1] for r in rs):.1f} s, user "
                  f"{statistics.median(r[2] for r in rs):.1f} s, system {statistics.median(r[3] for r in rs):.1f} s, "
                  f"{statistics.median(r[4] for r in rs):.0f} minor page faults")


if __name__ == "__main__":
    main()
