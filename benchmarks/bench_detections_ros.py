"""The planner on a robot's perception, through the nodes: crowd_sim publishing what a mounted people detector would
see (``publish_detections``) and the planner tracking people from it (``people_input:=detections``), against the
same planner on the true crowd (``/humans``), over the same test cases; both in one process, lockstep.

    . scripts/env.sh && python benchmarks/bench_detections_ros.py [--cases 200] [--noise 0.05] [--miss 0.1]
                                                                  [--policy sg_dqn] [--scenario simple]

Prints the paper's row of each (the simulator's own episode records) and the difference in success (the issue's goal:
within 0.02). The detector is mounted 0.2 m ahead of the robot's centre, turned 0.3 rad, so the frame transform is
exercised too.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from crowd_sim_node.metrics import compute_metrics, format_table  # noqa: E402
from sg_dqn_nav.ros.planner_node import PlannerNode  # noqa: E402
from sg_dqn_nav.ros.sim_node import CrowdSimNode  # noqa: E402
from sg_dqn_nav.ros.testing import executor_with, params, ros_context, spin_future  # noqa: E402

MOUNT = {"sensor_x": 0.2, "sensor_y": 0.0, "sensor_yaw": 0.3}


def run(cases: int, policy: str, scenario: str, detections: dict | None) -> dict:
    with ros_context() as (context, _):
        sim_params = dict(lockstep=True, episodes=cases, scenario=scenario, first_case=0, publish_markers=False)
        planner_params = dict(policy=policy, scenario=scenario, lockstep=True, use_sim_time=True)
        if detections is not None:
            sim_params.update(publish_detections=True, detection_noise=detections["noise"],
                              detection_miss_rate=detections["miss"], **MOUNT)
            planner_params.update(people_input="detections", **MOUNT)
        sim = CrowdSimNode(context=context, parameter_overrides=params(**sim_params))
        planner = PlannerNode(context=context, parameter_overrides=params(**planner_params))
        executor = executor_with(context, sim, planner)
        code = spin_future(executor, sim.done, timeout_s=60 + 10 * cases, what=f"{cases} episodes")
        if code != 0:
            raise SystemExit(f"crowd_sim exited {code}")
        metrics = compute_metrics(sim.records, sim.cfg.time_limit, sim.cfg.time_step, v_pref=sim.cfg.robot_v_pref)
        sim.destroy_node()
        planner.destroy_node()
    return metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--noise", type=float, default=0.05, help="detection noise per axis, m")
    ap.add_argument("--miss", type=float, default=0.1, help="probability of missing a person in a frame")
    ap.add_argument("--policy", default="sg_dqn")
    ap.add_argument("--scenario", default="simple")
    args = ap.parse_args()
    truth = run(args.cases, args.policy, args.scenario, None)
    seen = run(args.cases, args.policy, args.scenario, {"noise": args.noise, "miss": args.miss})
    print(f"{args.policy} on {args.scenario}, test cases 0..{args.cases - 1}, through the nodes (lockstep)")
    print(format_table([("true crowd", truth), (f"detections {args.noise} m, {args.miss} missed", seen)]))
    print(f"success through detections minus on the true crowd: {seen['success'] - truth['success']:+.3f} "
          f"(goal: within 0.02)")


if __name__ == "__main__":
    main()
