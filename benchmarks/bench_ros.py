"""ROS layer benchmarks: planner node state->command latency, and lockstep simulation speed.

    . scripts/env.sh && python benchmarks/bench_ros.py [--states 300] [--episodes 30] [--rounds 3] [--model PATH]
                                                       [--lockstep-only]

1. **Planner latency**: the colcon-installed ``planner`` runs as its own process (lockstep, one torch
   thread); this process publishes a state (``/odom`` + ``/humans``, new stamp) and times the wall
   clock until its ``/cmd_vel`` arrives: DDS both ways + the adapters + ``Policy.predict``. States
   are those of an ORCA episode of the simple scenario (5 humans). Policies: orca, and sg_dqn /
   dueling_dqn on ``--model``, the shipped model, or else an untrained network of the shipped sizes
   (latency does not depend on the weights).
2. **Lockstep speed**: ``crowd_sim`` + ``planner`` (orca) + ``recorder`` as three processes for
   ``--episodes`` episodes; sim seconds per wall second between the first and the last
   ``/crowd_sim/episode`` report seen by a probe in this process, and the CPU each process spent per
   step; every node on rclpy's ``SingleThreadedExecutor`` and on our ``LeanExecutor``
   (``SG_DQN_NAV_EXECUTOR``), alternating for ``--rounds`` rounds; plus the sim and planner nodes in one
   process on one executor (no recorder), for comparison.
"""
from __future__ import annotations

import argparse
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from crowd_sim_node.config import SimConfig  # noqa: E402
from crowd_sim_node.env import CrowdSim  # noqa: E402
from msg_adapters import EpisodeReport, from_diagnostic_array  # noqa: E402
from msg_adapters import topics as T  # noqa: E402
from sg_dqn_nav.ros.executables import find_executable  # noqa: E402
from sg_dqn_nav.ros.spin import EXECUTOR_ENV  # noqa: E402
from sg_dqn_nav.ros.testing import (StateProbe, executor_with, params, ros_context, spin_future,  # noqa: E402
                                    spin_until)


def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(15)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def episode_states(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` world-frame states along ORCA episodes of the simple scenario."""
    from sg_dqn_nav.methods import make_policy

    cfg = SimConfig.for_scenario("simple")
    sim, policy, states, case = CrowdSim(cfg), make_policy("orca", cfg), [], 0
    while len(states) < n:
        obs = sim.reset("test", case)
        while not sim.done and len(states) < n:
            states.append((obs.robot.copy(), obs.humans.copy()))
            obs = sim.step(policy.predict(obs.robot, obs.humans)).observation
        case += 1
    return states


def untrained_checkpoint(folder: Path) -> Path:
    from sg_dqn_nav.methods.sg_dqn.networks import DuelingQNetwork, EnvironmentModel
    from sg_dqn_nav.methods.sg_dqn.policy import save_checkpoint

    return save_checkpoint(folder / "untrained.pt", DuelingQNetwork(), EnvironmentModel(),
                           SimConfig.for_scenario("simple"))


def planner_latency(policy: str, model: str, states, warmup: int = 20) -> dict:
    with ros_context() as (context, domain):
        cmd = [str(find_executable("planner")), "--ros-args", "-p", f"policy:={policy}", "-p", "lockstep:=true"]
        if model:
            cmd += ["-p", f"model:={model}"]
        proc = subprocess.Popen(cmd, env=_env(domain), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            probe = StateProbe(context=context)
            executor = executor_with(context, probe)
            probe.publish_goal(states[0][0][5:7])
            spin_until(executor, lambda: probe.odom_pub.get_subscription_count() > 0
                       and probe.humans_pub.get_subscription_count() > 0 and probe.cmd_sub.get_publisher_count() > 0,
                       timeout_s=60, what="the planner process")
            latencies = []
            for i, (robot, humans) in enumerate(states[:warmup] + states):
                answer = probe.next_command()
                t0 = time.perf_counter()
                probe.publish_state(robot, humans, (i + 1) * 250_000_000)
                spin_future(executor, answer, timeout_s=10, what=f"the answer to state {i}")
                if i >= warmup:
                    latencies.append((probe.command_times[-1] - t0) * 1e3)
        finally:
            out = proc.stdout.read() if _stop(proc) != 0 else ""
    if out:
        print(out, file=sys.stderr)
    lat = np.asarray(latencies)
    return {"p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)), "mean": float(lat.mean()),
            "n": len(lat)}


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def lockstep_speed_processes(episodes: int, marker_period: float | None = None, recorder: bool = True) -> dict:
    """Sim seconds per wall second of lockstep ORCA episodes in three processes (sim, planner and, unless
    ``recorder`` is false, recorder), and each process's CPU ms per step. Timed from the first episode report to
    the last, so start-up (imports, discovery) is left out. While timed, the probe here listens to the episode
    reports only: it adds no work per step."""
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    with ros_context() as (context, domain), tempfile.TemporaryDirectory() as tmp:
        env = _env(domain)
        exe = {n: str(find_executable(n)) for n in ("crowd_sim", "planner", "recorder")}
        procs = {
            "planner": subprocess.Popen([exe["planner"], "--ros-args", "-p", "policy:=orca", "-p", "lockstep:=true",
                                         "-p", "use_sim_time:=true"], env=env, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL),
        }
        if recorder:
            procs["recorder"] = subprocess.Popen([exe["recorder"], "--ros-args", "-p", f"output_dir:={tmp}",
                                                  "-p", "use_sim_time:=true"],
                                                 env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        probe = Node("speed_probe", context=context)
        reports, cpu = [], []

        def on_report(msg) -> None:
            reports.append((time.perf_counter(), from_diagnostic_array(msg, EpisodeReport)))
            if len(reports) == 1:
                listener.destroy_node()  # its readers were for the start only: no extra reader while timed
            if len(reports) in (1, episodes):
                cpu.append({name: cpu_seconds(proc.pid) for name, proc in procs.items()})

        probe.create_subscription(T.TOPICS[T.EPISODE].msg_type, T.EPISODE, on_report, T.REPORT_QOS)
        # The simulator waits for these two readers too, so it starts only once this process is discovered (else
        # the first reports can reach the probe late, in a burst). Their node is never spun (DDS keeps the
        # latest state in a best-effort depth-1 queue and nothing here takes it) and is destroyed at the first
        # report: each reader costs the simulator a delivery per publish, which the demo does not have.
        listener = Node("speed_probe_listener", context=context)
        unread = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        for name in (T.ODOM, T.HUMANS):
            listener.create_subscription(T.TOPICS[name].msg_type, name, lambda m: None, unread)
        procs["crowd_sim"] = subprocess.Popen(
            [exe["crowd_sim"], "--ros-args", "-p", "lockstep:=true", "-p", f"episodes:={episodes}",
             "-p", f"wait_for_subscribers:={len(procs) + 1}", "-p", "cmd_timeout:=2.0", "-p", "startup_timeout:=60.0"]
            + ([] if marker_period is None else ["-p", f"marker_period:={marker_period}"]),
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sim = procs["crowd_sim"]
        try:
            spin_until(executor_with(context, probe), lambda: len(reports) == episodes or sim.poll() is not None,
                       timeout_s=300, what="the episodes")
            if len(reports) != episodes:
                raise RuntimeError(f"crowd_sim exited with {sim.returncode} after {len(reports)} episode(s)")
        finally:
            for proc in procs.values():
                _stop(proc)
    timed = [r for _, r in reports[1:]]  # the episodes after the first report
    wall = reports[-1][0] - reports[0][0]
    if wall < sum(r.steps for r in timed) / 5000:  # > 5000 steps/s: the reports came in a burst
        raise RuntimeError(f"{len(timed)} episode reports arrived within {wall * 1e3:.1f} ms: not a timing")
    steps = sum(r.steps for r in timed)
    return {"episodes": len(timed), "sim_s": sum(r.time for r in timed), "wall_s": wall,
            "x_real_time": sum(r.time for r in timed) / wall, "steps_per_s": steps / wall,
            "cpu_ms_per_step": {name: (cpu[1][name] - cpu[0][name]) / steps * 1e3 for name in cpu[0]}}


def lockstep_speed_in_process(episodes: int) -> dict:
    from sg_dqn_nav.ros.sim_node import CrowdSimNode
    from sg_dqn_nav.ros.planner_node import PlannerNode

    with ros_context() as (context, _):
        sim = CrowdSimNode(context=context, parameter_overrides=params(lockstep=True, episodes=episodes,
                                                                       publish_markers=True))
        planner = PlannerNode(context=context, parameter_overrides=params(policy="orca", lockstep=True))
        executor = executor_with(context, sim, planner)
        spin_until(executor, lambda: sim._running, what="the simulator start")
        t0 = time.perf_counter()
        spin_future(executor, sim.done, timeout_s=600, what="the episodes")
        wall = time.perf_counter() - t0
    sim_time = sum(r.time for r in sim.records)
    return {"episodes": episodes, "sim_s": sim_time, "wall_s": wall, "x_real_time": sim_time / wall,
            "steps_per_s": sum(len(r.rewards) for r in sim.records) / wall}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--states", type=int, default=300)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--rounds", type=int, default=3, help="lockstep rounds per executor")
    parser.add_argument("--lockstep-only", action="store_true", help="skip the planner latency")
    parser.add_argument("--model", default=None, help="SG-DQN checkpoint (default: shipped, else untrained)")
    args = parser.parse_args()
    if args.episodes < 2:
        parser.error("--episodes must be >= 2 (lockstep is timed from the first episode report to the last)")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # run the finally blocks: stop the child processes
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}")
    states = [] if args.lockstep_only else episode_states(args.states)
    with tempfile.TemporaryDirectory() as tmp:
        model = args.model
        if model is None:
            try:
                from sg_dqn_nav.common.checkpoint import shipped_model

                model = str(shipped_model("simple"))
            except FileNotFoundError:
                model = str(untrained_checkpoint(Path(tmp)))
                print("sg_dqn/dueling_dqn: no shipped model, timing an untrained network of the same size")
        if states:
            print(f"\nplanner node latency, state published -> /cmd_vel received ({args.states} states, 5 humans):")
        for policy in ("orca", "dueling_dqn", "sg_dqn") if states else ():
            r = planner_latency(policy, "" if policy == "orca" else model, states)
            print(f"  {policy:12s} p50 {r['p50']:6.2f} ms   p99 {r['p99']:6.2f} ms   mean {r['mean']:6.2f} ms")
    print(f"\nlockstep simulation speed, orca, {args.episodes} episodes (timed after the first), three processes "
          f"(sim, planner, recorder), the executor of every node alternating, {args.rounds} rounds:")
    runs: dict[str, list[dict]] = {"rclpy": [], "lean": []}
    for _ in range(args.rounds):
        for choice, results in runs.items():  # interleaved: both see the same machine
            os.environ[EXECUTOR_ENV] = choice
            results.append(lockstep_speed_processes(args.episodes))
            r = results[-1]
            cpu = ", ".join(f"{name} {ms:.2f}" for name, ms in r["cpu_ms_per_step"].items())
            print(f"  {choice:5s} executor: {r['x_real_time']:6.1f}x real time ({r['steps_per_s']:.0f} steps/s; "
                  f"CPU ms per step: {cpu})")
    os.environ.pop(EXECUTOR_ENV)
    for choice, results in runs.items():
        speeds = sorted(r["x_real_time"] for r in results)
        print(f"  median, {choice} executor: {speeds[len(speeds) // 2]:.1f}x real time")
    r = lockstep_speed_in_process(args.episodes)
    print(f"  1 process, 1 executor (sim, planner): {r['x_real_time']:6.1f}x real time "
          f"({r['steps_per_s']:.0f} steps/s, {r['sim_s']:.1f} sim s in {r['wall_s']:.2f} wall s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
