"""Where the navigation time goes: path length against speed, per method, on test cases (successful episodes).

For each policy's shipped model, runs test cases 0..N-1 one by one and reports over the successful episodes the
navigation time, the robot's mean speed, its path length beside the start-to-end distance, and the steps it
moved slower than 0.3 m/s. A method that is slower because it detours has a longer path at the same speed.

    python benchmarks/path_stats.py [--scenario simple] [--cases 100] [--policies sg_dqn mp_rgl lm_sarl ...]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from crowd_sim_node.config import SimConfig  # noqa: E402
from crowd_sim_node.env import CrowdSim  # noqa: E402
from sg_dqn_nav.names import TABLE_POLICIES  # noqa: E402
from sg_dqn_nav.policies import make_policy  # noqa: E402

SLOW = 0.3
"""m/s: below this a step counts as slow (the action set's lowest non-zero speed is 0.2)."""


def path_stats(name: str, cfg: SimConfig, cases: int) -> dict:
    policy = make_policy(name, cfg, None)
    rows = []
    for case in range(cases):
        sim = CrowdSim(cfg)
        obs = sim.reset("test", case)
        policy.reset()
        positions, speeds = [obs.robot[:2].copy()], []
        while True:
            res = sim.step(policy.predict(obs.robot, obs.humans))
            obs = res.observation
            positions.append(obs.robot[:2].copy())
            speeds.append(float(np.hypot(*obs.robot[2:4])))
            if res.done:
                break
        if res.outcome.name.lower() != "success":
            continue
        p = np.array(positions)
        rows.append((len(speeds) * cfg.time_step, np.mean(speeds), np.linalg.norm(np.diff(p, axis=0), axis=1).sum(),
                     np.linalg.norm(p[-1] - p[0]), np.sum(np.array(speeds) < SLOW)))
    r = np.array(rows)
    return dict(successes=len(r), nav_time=r[:, 0].mean(), speed=r[:, 1].mean(), path=r[:, 2].mean(),
                straight=r[:, 3].mean(), slow_steps=r[:, 4].mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="simple", choices=("simple", "complex"))
    parser.add_argument("--cases", type=int, default=100)
    parser.add_argument("--policies", nargs="+", default=list(TABLE_POLICIES), choices=TABLE_POLICIES)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = SimConfig.for_scenario(args.scenario)
    print(f"{args.scenario} scenario, test cases 0..{args.cases - 1}, successful episodes, shipped models")
    print("| method | successes | Nav. Time (s) | mean speed (m/s) | path (m) | start-to-end (m) | "
          f"steps < {SLOW} m/s |")
    print("|---|---|---|---|---|---|---|")
    for name in args.policies:
        s = path_stats(name, cfg, args.cases)
        print(f"| {name} | {s['successes']} | {s['nav_time']:.2f} | {s['speed']:.3f} | {s['path']:.2f} | "
              f"{s['straight']:.2f} | {s['slow_steps']:.1f} |")


if __name__ == "__main__":
    main()
