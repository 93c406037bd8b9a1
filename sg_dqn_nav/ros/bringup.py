"""``sg-dqn-nav-demo``: simulator, planner and recorder as three processes, then metrics and a figure.

Starts the colcon-installed ``crowd_sim``, ``planner`` and ``recorder`` executables (found with the
``ros2 run`` rule of :mod:`sg_dqn_nav.ros.executables`) on one private ROS_DOMAIN_ID (from
``domain_coordinator``, localhost discovery only), in lockstep with sim time, for N episodes. When
the simulator exits it stops the planner and the recorder with SIGINT, computes the paper's metrics
from the bags (:func:`sg_dqn_nav.ros.bags.bag_metrics`), prints the table, saves a trajectory figure
and exits 0. Ctrl-C (or SIGTERM) stops the children with SIGINT, so the recorder still closes its
bags, and exits 130. ``launch/demo.launch.py`` is the same bring-up for a full ROS installation.

Usage: ``sg-dqn-nav-demo --episodes 20 --policy orca`` (or ``python -m sg_dqn_nav.ros.bringup``).
"""
from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import math
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from crowd_sim_node.config import SCENARIOS

from msg_adapters import topics as T

from ..common.registry import POLICY_NAMES
from ..common.settings import PlannerConfig
from .executables import find_executable, package_prefix

CHILDREN = ("recorder", "planner", "crowd_sim")
"""Start order: the recorder and the planner first; the simulator waits for both (2 subscribers)."""


class _Stop(Exception):
    """Ctrl-C or SIGTERM."""


def _raise_stop(signum, frame):  # noqa: ARG001
    raise _Stop()


PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Runs in each child before its executable: Linux sends it SIGTERM when the demo process dies, even by
    SIGKILL (a test harness's timeout), so no simulator or planner is left running on its own."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
    except (OSError, AttributeError):  # not Linux: the children are stopped by _stop only
        pass


def _params_file(name: str) -> list[str]:
    path = package_prefix() / "share" / "sg_dqn_nav" / "config" / f"{name}.yaml"
    return ["--params-file", str(path)] if path.is_file() else []


def child_commands(args: argparse.Namespace, bags: Path) -> dict[str, list[str]]:
    """The three command lines (executable, the installed config file, then -p overrides)."""
    def cmd(name: str, **params) -> list[str]:
        line = [str(find_executable(name)), "--ros-args", *_params_file(name)]
        for key, value in params.items():
            value = str(value).lower() if isinstance(value, bool) else value
            line += ["-p", f"{key}:={value}"]
        return line

    planner = dict(policy=args.policy, scenario=args.scenario, lockstep=True, use_sim_time=True)
    recorder = dict(output_dir=bags, policy=args.policy, use_sim_time=True)
    sim = dict(scenario=args.scenario, phase=args.phase, first_case=args.first_case, episodes=args.episodes,
               lockstep=True, wait_for_subscribers=2, startup_timeout=args.startup_timeout,
               cmd_timeout=args.cmd_timeout)
    if args.model:
        planner["model"] = args.model
    if args.robot:
        # What a differential-drive robot has: a unicycle base taking TwistStamped, people from a detector (the
        # simulated one, in the sensor frame), the planner tracking them; the recorder keeps the detections too.
        turn = f"{args.rotation_constraint!r}"
        planner.update(robot_kinematics="unicycle", rotation_constraint=turn, people_input="detections",
                       enable_stamped_cmd_vel=True)
        sim.update(sim=f"robot_kinematics=unicycle;rotation_constraint={turn}", publish_detections=True,
                   enable_stamped_cmd_vel=True)
        recorder.update(enable_stamped_cmd_vel=True, topics="[" + ",".join((*T.RECORDED_TOPICS, T.PEOPLE)) + "]")
    return {"recorder": cmd("recorder", **recorder), "planner": cmd("planner", **planner),
            "crowd_sim": cmd("crowd_sim", **sim)}


def _stop(procs: dict[str, subprocess.Popen], names, timeout: float) -> None:
    """SIGINT, then SIGTERM, then SIGKILL, each after ``timeout`` s."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        alive = [n for n in names if procs.get(n) is not None and procs[n].poll() is None]
        if not alive:
            return
        for n in alive:
            procs[n].send_signal(sig)
        deadline = time.monotonic() + timeout
        for n in alive:
            with contextlib.suppress(subprocess.TimeoutExpired):
                procs[n].wait(max(0.0, deadline - time.monotonic()))
        if sig != signal.SIGKILL and any(procs[n].poll() is None for n in alive):
            print(f"demo: {[n for n in alive if procs[n].poll() is None]} ignored {sig.name}", file=sys.stderr)


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def _check_policy(args: argparse.Namespace) -> None:
    """Fail early, with the planner's own error, if the policy cannot be built."""
    from crowd_sim_node.config import SimConfig

    from .planner_node import build_policy

    cfg = SimConfig.for_scenario(args.scenario)
    build_policy(args.policy, args.scenario, args.model or "", -1, PlannerConfig.width, cfg.robot_radius,
                 cfg.robot_v_pref, *_robot(args))


def _robot(args: argparse.Namespace) -> tuple[str, float]:
    """(robot_kinematics, rotation_constraint) of the demo's robot."""
    return ("unicycle", args.rotation_constraint) if args.robot else ("holonomic", math.pi)


def run(args: argparse.Namespace) -> int:
    import domain_coordinator

    out = Path(args.output or Path("runs") / "demo" / datetime.now().strftime("%Y%m%d-%H%M%S"))
    bags, logs = out / "bags", out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    try:
        _check_policy(args)
    except Exception as exc:  # noqa: BLE001 - report any failure to build in one line
        print(f"demo: policy {args.policy!r} cannot be built ({type(exc).__name__}: {exc}); "
              "try --policy orca", file=sys.stderr)
        return 2
    commands = child_commands(args, bags)
    procs: dict[str, subprocess.Popen] = {}
    previous = {s: signal.signal(s, _raise_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    interrupted = False
    with domain_coordinator.domain_id() as domain:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   PYTHONUNBUFFERED="1")
        env.pop("ROS_LOCALHOST_ONLY", None)
        robot = (f", unicycle robot (+-{args.rotation_constraint:.3f} rad a step), people from detections, "
                 "stamped commands") if args.robot else ""
        print(f"demo: {args.episodes} episode(s) of {args.policy} on {args.scenario}{robot} "
              f"(ROS_DOMAIN_ID={domain}); logs in {logs}")
        t0 = time.monotonic()
        try:
            for name in CHILDREN:
                with open(logs / f"{name}.log", "wb") as log:
                    procs[name] = subprocess.Popen(commands[name], env=env, stdout=log, stderr=subprocess.STDOUT,
                                                   start_new_session=True, preexec_fn=_die_with_parent)
            deadline = t0 + args.timeout
            while procs["crowd_sim"].poll() is None:
                dead = [n for n in ("planner", "recorder") if procs[n].poll() is not None]
                if dead or time.monotonic() > deadline:
                    why = f"{dead} exited early" if dead else f"timed out after {args.timeout:.0f} s"
                    print(f"demo: {why}; stopping", file=sys.stderr)
                    break
                time.sleep(0.1)
        except _Stop:
            interrupted = True
            print("demo: interrupted, stopping the children with SIGINT", file=sys.stderr)
        finally:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            _stop(procs, ("crowd_sim",), 10.0)
            _stop(procs, ("planner", "recorder"), 10.0)
            for s, handler in previous.items():
                signal.signal(s, handler)
        wall = time.monotonic() - t0
    codes = {n: p.returncode for n, p in procs.items()}
    for name, code in codes.items():
        if code != 0:
            print(f"demo: {name} exited with {code}; last lines of {logs / (name + '.log')}:\n"
                  f"{_tail(logs / (name + '.log'))}", file=sys.stderr)
    code = _report(args, out, bags, wall, interrupted)
    if interrupted:
        return 130
    return code if all(c == 0 for c in codes.values()) else 1


def _report(args: argparse.Namespace, out: Path, bags: Path, wall: float, interrupted: bool) -> int:
    """Metrics table from the bags, optional in-process comparison, figure; returns the exit code."""
    from .bags import bag_metrics, format_report, read_bag
    from ..tools.figures import trajectory_figure

    try:
        groups = bag_metrics(bags)
    except (FileNotFoundError, ValueError) as exc:
        print(f"demo: no metrics: {exc}", file=sys.stderr)
        return 1
    print(format_report(groups))
    finished = sum(key["bags"] for key, _, _ in groups)
    sim_time = sum(r.time for _, records, _ in groups for r in records)
    print(f"{finished} episode(s), {sim_time:.1f} s of sim time in {wall:.1f} s wall "
          f"({sim_time / max(wall, 1e-9):.1f}x real time); bags in {bags}")
    if args.compare_evaluate and not interrupted:
        from crowd_sim_node.config import SimConfig
        from crowd_sim_node.metrics import format_table

        from ..evaluate import evaluate
        from .planner_node import build_policy

        kinematics, turn = _robot(args)
        cfg = SimConfig.for_scenario(args.scenario, robot_kinematics=kinematics, rotation_constraint=turn)
        policy = build_policy(args.policy, args.scenario, args.model or "", -1, PlannerConfig.width, cfg.robot_radius,
                              cfg.robot_v_pref, kinematics, turn)
        metrics, _ = evaluate(policy, cfg, args.first_case, args.episodes, args.phase, progress=False)
        print("in-process `sg-dqn-nav evaluate` on the same cases (float64 state, no ROS):")
        print(format_table([(args.policy, metrics)]))
    # the episodes' own bags: not a late_messages bag, a cut one or any other that bag_metrics skipped
    episode_bags = sorted(Path(p) for key, _, _ in groups for p in key["counted_bags"])
    figure = trajectory_figure([read_bag(p) for p in episode_bags[:6]], out / "trajectories.png")
    (out / "metrics.json").write_text(json.dumps([{**key, **metrics, "run_time_ms": None}  # N/A from bags
                                                  for key, _, metrics in groups], indent=1))
    print(f"figure: {figure}")
    from ..tools.render import write
    from .figure import frames_from_bag

    first = episode_bags[0]
    gif = write(frames_from_bag(first), out / f"{first.name}.gif")
    print(f"animation of the first episode: {gif}")
    complete = finished == args.episodes
    if not complete and not interrupted:
        print(f"demo: only {finished} of {args.episodes} episodes finished", file=sys.stderr)
    return 0 if complete else 1


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sg-dqn-nav-demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=20, help="number of episodes (default 20)")
    p.add_argument("--policy", default="sg_dqn", choices=POLICY_NAMES,
                   help="planner policy (default sg_dqn, which needs the shipped model)")
    p.add_argument("--model", default=None, help="checkpoint for a learned policy (default: shipped model)")
    p.add_argument("--scenario", default="simple", choices=SCENARIOS)
    p.add_argument("--phase", default="test", choices=("test", "val", "train"))
    p.add_argument("--first-case", type=int, default=0)
    p.add_argument("--output", default=None, help="run folder (default runs/demo/<date-time>)")
    p.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit for the run, s (default 600)")
    p.add_argument("--startup-timeout", type=float, default=60.0,
                   help="how long the simulator waits for the planner and recorder, s (default 60)")
    p.add_argument("--cmd-timeout", type=float, default=2.0,
                   help="wall seconds the simulator waits for each command (default 2)")
    p.add_argument("--compare-evaluate", action="store_true",
                   help="also run `sg-dqn-nav evaluate` in-process on the same cases and print its row (on the "
                        "true states: with --robot it is not the same run)")
    p.add_argument("--robot", action="store_true",
                   help="a differential-drive robot: unicycle kinematics, people from simulated detections through "
                        "the planner's tracker, TwistStamped commands (the shipped unicycle model)")
    p.add_argument("--rotation-constraint", type=float, default=math.pi,
                   help="with --robot: the robot's largest turn a step, rad (the model's; default pi)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.episodes < 1 or args.first_case < 0:
        print("demo: need --episodes >= 1 and --first-case >= 0", file=sys.stderr)
        return 2
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
