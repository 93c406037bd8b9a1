"""Long-run memory of the nodes: crowd_sim, planner and recorder as three processes (lockstep), resident memory
of each sampled every ``--every`` episodes.

    . scripts/env.sh && python benchmarks/bench_memory.py [--episodes 2000] [--every 100] [--policy sg_dqn]
                                                          [--json results/memory/NAME.json]

The recorder writes its bags into a temporary folder (removed at the end). A probe in this process listens to
the episode reports only. Reported per process: RSS (VmRSS, MB) at each sample, and the growth per episode
as the least-squares slope over the second half of the samples (the first half holds the start-up: DDS
histories of ``RECORD_DEPTH`` messages per topic fill during the first ~25 episodes, the allocator's arenas
and torch's caches settle). Memory, not time: no timing is asserted anywhere.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_ros import _env, _stop  # noqa: E402

from msg_adapters import EpisodeReport, from_diagnostic_array  # noqa: E402
from msg_adapters import topics as T  # noqa: E402
from sg_dqn_nav.ros.executables import find_executable  # noqa: E402
from sg_dqn_nav.ros.testing import executor_with, ros_context, spin_until  # noqa: E402


def rss_mb(pid: int) -> float:
    """Resident memory of process ``pid`` (VmRSS, MB)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for pid {pid}")


RSS_PARTS = ("RssAnon", "RssFile", "RssShmem")
"""VmRSS's three parts (/proc/PID/status): the process's own memory, mapped files, shared memory (e.g. a DDS
shared-memory transport's segments)."""


def rss_parts_mb(pid: int) -> dict[str, float]:
    """:data:`RSS_PARTS` of process ``pid``, MB."""
    parts = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key = line.split(":")[0]
        if key in RSS_PARTS:
            parts[key] = int(line.split()[1]) / 1024
    return parts


def slope_kb_per_episode(episodes: list[int], mb: list[float]) -> float:
    """Least-squares growth over the second half of the samples, kB an episode."""
    half = len(episodes) // 2
    x, y = np.asarray(episodes[half:], float), np.asarray(mb[half:], float)
    if len(x) < 2:
        return float("nan")
    return float(np.polyfit(x, y, 1)[0] * 1024)


def run(episodes: int, every: int, policy: str, extra_env: dict[str, str] | None = None,
        sim_params: list[str] | None = None) -> dict:
    import subprocess

    from rclpy.node import Node

    with ros_context() as (context, domain), tempfile.TemporaryDirectory() as tmp:
        env = {**_env(domain), **(extra_env or {})}
        exe = {n: str(find_executable(n)) for n in ("crowd_sim", "planner", "recorder")}
        quiet = {"env": env, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        procs = {
            "planner": subprocess.Popen([exe["planner"], "--ros-args", "-p", f"policy:={policy}",
                                         "-p", "lockstep:=true", "-p", "use_sim_time:=true"], **quiet),
            "recorder": subprocess.Popen([exe["recorder"], "--ros-args", "-p", f"output_dir:={tmp}",
                                          "-p", "use_sim_time:=true"], **quiet),
        }
        probe = Node("memory_probe", context=context)
        reports: list[EpisodeReport] = []
        probe.create_subscription(T.TOPICS[T.EPISODE].msg_type, T.EPISODE,
                                  lambda m: reports.append(from_diagnostic_array(m, EpisodeReport)), T.REPORT_QOS)
        executor = executor_with(context, probe)
        procs["crowd_sim"] = subprocess.Popen([exe["crowd_sim"], "--ros-args", "-p", "lockstep:=true",
                                               "-p", f"episodes:={episodes}", "-p", "wait_for_subscribers:=2",
                                               *(x for param in sim_params or [] for x in ("-p", param))],
                                              **quiet)
        samples: dict[str, list[float]] = {name: [] for name in procs}
        parts: dict[str, dict[str, list[float]]] = {name: {part: [] for part in RSS_PARTS} for name in procs}
        at: list[int] = []
        t0 = time.monotonic()
        try:
            for target in range(every, episodes + 1, every):
                spin_until(executor, lambda n=target: len(reports) >= n, timeout_s=600,
                           what=f"{target} episode reports")
                at.append(len(reports))
                for name, proc in procs.items():
                    samples[name].append(rss_mb(proc.pid))
                    for part, mb in rss_parts_mb(proc.pid).items():
                        parts[name][part].append(mb)
                print(f"{at[-1]:6d} episodes, {time.monotonic() - t0:7.1f} s: " + ", ".join(
                    f"{name} {samples[name][-1]:.1f} MB" for name in procs), flush=True)
        finally:
            for proc in procs.values():
                _stop(proc)
            probe.destroy_node()
    return {"episodes": at, "rss_mb": samples, "rss_parts_mb": parts, "policy": policy, "env": extra_env or {},
            "sim_params": sim_params or [],
            "growth_kb_per_episode": {n: slope_kb_per_episode(at, s) for n, s in samples.items()},
            "parts_growth_kb_per_episode": {n: {part: slope_kb_per_episode(at, v) for part, v in p.items()}
                                            for n, p in parts.items()},
            "machine": f"{platform.machine()} {platform.processor() or ''}".strip()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--every", type=int, default=100, help="sample every this many episodes")
    parser.add_argument("--policy", default="sg_dqn", help="the planner's policy (its shipped model)")
    parser.add_argument("--json", type=Path, help="write the samples and slopes here")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                        help="an environment variable for the three nodes (e.g. FASTDDS_BUILTIN_TRANSPORTS=UDPv4); "
                             "repeatable")
    parser.add_argument("--sim-param", action="append", default=[], metavar="NAME:=VALUE",
                        help="a crowd_sim parameter (e.g. publish_markers:=false); repeatable")
    args = parser.parse_args()
    if args.every < 1 or args.episodes < 2 * args.every:
        parser.error("--episodes must be at least twice --every (>= 1)")
    if any("=" not in item for item in args.env):
        parser.error("--env takes KEY=VALUE")
    result = run(args.episodes, args.every, args.policy, dict(item.split("=", 1) for item in args.env),
                 args.sim_param)
    for name, growth in result["growth_kb_per_episode"].items():
        first, last = result["rss_mb"][name][0], result["rss_mb"][name][-1]
        split = ", ".join(f"{part} {g:+.2f}" for part, g in result["parts_growth_kb_per_episode"][name].items())
        print(f"{name:10s} {first:7.1f} -> {last:7.1f} MB; second half {growth:+.2f} kB an episode ({split})")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
