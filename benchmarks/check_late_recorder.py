"""A recorder that joins a running lockstep simulation late: does every bag hold only its own episode?

    . scripts/env.sh && python benchmarks/check_late_recorder.py [--runs 3] [--join-after 20] [--record-for 15]

Each run starts the ORCA planner and ``crowd_sim`` (lockstep) as processes, starts the recorder ``--join-after``
wall seconds later (it first receives the publishers' transient-local history: up to 1000 step and episode reports
and commands, while the live states stream in), stops it with SIGINT after ``--record-for`` seconds, and reads
every bag. A bag is **misfiled** when it holds step reports of more than one case, or states stamped outside its
episode report's stretch. Under load the late recorder's reader queues overflow and drop step reports (terminal
ones included), which is where the misfiling came from (docs/results.md, issue 40). Prints bags and misfiled
bags per run; exit 1 if any bag is misfiled.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_ros import _env, _stop  # noqa: E402

from sg_dqn_nav.ros.bags import find_bags, read_bag, unfinished_bag_folders  # noqa: E402
from sg_dqn_nav.ros.executables import find_executable  # noqa: E402
from sg_dqn_nav.ros.testing import ros_context  # noqa: E402


def misfiled(folder: Path) -> tuple[int, list[str]]:
    """(bags, names of the misfiled ones) under ``folder``."""
    bags = sorted([*find_bags(folder), *unfinished_bag_folders(folder)])
    bad = []
    for path in bags:
        ep = read_bag(path)
        cases = {s.case_id for s in ep.steps} | ({ep.report.case_id} if ep.report else set())
        outside = ep.report is not None and any(not ep.report.start_ns <= t <= ep.report.end_ns
                                                for t in ep.stamps_ns)
        if len(cases) > 1 or outside:
            bad.append(f"{path.name} (cases {sorted(cases)}, {len(ep.stamps_ns)} states)")
    return len(bags), bad


def one_run(join_after: float, record_for: float) -> tuple[int, list[str]]:
    import subprocess

    with ros_context() as (_, domain), tempfile.TemporaryDirectory() as tmp:
        env = _env(domain)
        quiet = {"env": env, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        planner = subprocess.Popen([str(find_executable("planner")), "--ros-args", "-p", "policy:=orca",
                                    "-p", "lockstep:=true", "-p", "use_sim_time:=true"], **quiet)
        sim = subprocess.Popen([str(find_executable("crowd_sim")), "--ros-args", "-p", "lockstep:=true",
                                "-p", "episodes:=100000", "-p", "wait_for_subscribers:=1"], **quiet)
        recorder = None
        try:
            time.sleep(join_after)
            recorder = subprocess.Popen([str(find_executable("recorder")), "--ros-args", "-p", f"output_dir:={tmp}",
                                         "-p", "use_sim_time:=true"], **quiet)
            time.sleep(record_for)
        finally:
            for proc in (recorder, sim, planner):
                if proc is not None:
                    _stop(proc)
        return misfiled(Path(tmp))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--join-after", type=float, default=20.0, help="wall s before the recorder starts")
    parser.add_argument("--record-for", type=float, default=15.0, help="wall s it records")
    args = parser.parse_args()
    if args.runs < 1 or args.join_after < 0 or args.record_for <= 0:
        parser.error("--runs >= 1, --join-after >= 0 and --record-for > 0")
    total_bad = 0
    for run in range(args.runs):
        bags, bad = one_run(args.join_after, args.record_for)
        total_bad += len(bad)
        print(f"run {run}: {bags} bags, {len(bad)} misfiled" + "".join(f"\n  {b}" for b in bad[:5]), flush=True)
    return 1 if total_bad else 0


if __name__ == "__main__":
    sys.exit(main())
