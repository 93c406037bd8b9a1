"""How far our simulator is from the reference simulator on the recorded reference episodes.

Replays every episode of ``shared/reference/ref_episodes/`` open-loop (initial crowd, robot actions,
recorded goals) under our default settings and under each older behaviour, and prints the largest
position difference, the largest reward difference, the steps whose event differs and the episodes
that end differently. (The pass/fail version with the fixture's tolerances is
``test/test_reference_episodes.py``.)

    python benchmarks/replay_reference.py [--fixture DIR]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from crowd_sim_node.config import SimConfig
from crowd_sim_node.env import CrowdSim, Outcome
from crowd_sim_node.reference_data import reference_dir

VARIANTS = {
    "default (reference rules)": {},
    "velocity kept at a new goal": {"regoal_resets_velocity": False},
    "consecutive at-goal count": {"regoal_count": "consecutive"},
    "timeout at 30 s": {"timeout_rule": "time_limit"},
    "all three old behaviours": {"regoal_resets_velocity": False, "regoal_count": "consecutive",
                                 "timeout_rule": "time_limit"},
}
EVENT = {Outcome.SUCCESS: "ReachGoal", Outcome.COLLISION: "Collision", Outcome.TIMEOUT: "Timeout"}


def replay(cfg: SimConfig, ep: dict) -> dict:
    """Replay one episode without asserting; differences against the recording."""
    sim = CrowdSim(cfg)
    sim.reset_to(np.asarray(ep["init"]["humans"]))
    worst_pos = worst_reward = 0.0
    event_diffs = 0
    outcome, done_at = None, None
    for t, st in enumerate(ep["traj"]):
        sim.set_human_goals(st["goals"])
        res = sim.step(st["a"])
        worst_pos = max(worst_pos, float(np.abs(res.observation.humans[:, 0:2] - st["hpos"]).max()),
                        float(np.abs(res.observation.robot[0:2] - st["rpos"]).max()))
        worst_reward = max(worst_reward, abs(res.reward - st["reward"]))
        event = EVENT.get(res.outcome, "Discomfort" if res.discomfort else "Nothing")
        event_diffs += event != st["info"]
        if res.done:  # the recording may go on (the reference did not end here): a different ending
            outcome, done_at = res.outcome.name.lower(), t
            break
    ended_same = outcome == ep["outcome"] and done_at == len(ep["traj"]) - 1
    return {"pos": worst_pos, "reward": worst_reward, "events": event_diffs, "ended_same": ended_same}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--fixture", type=Path, default=reference_dir("ref_episodes"),
                        help="the ref_episodes folder (default: shared/reference/ref_episodes)")
    args = parser.parse_args()
    if args.fixture is None:
        parser.error("shared/reference/ref_episodes not found: pass --fixture or set SG_DQN_NAV_SHARED")
    print("| scenario | simulator | max position diff (m) | max reward diff | steps with another event | "
          "episodes ending differently |")
    print("|---|---|---|---|---|---|")
    for scenario in ("simple", "complex"):
        data = json.loads((args.fixture / f"{scenario}_cases000-049.json").read_text())
        for name, overrides in VARIANTS.items():
            cfg = SimConfig.for_scenario(scenario, **overrides)
            rows = [replay(cfg, ep) for ep in data["episodes"]]
            steps = sum(len(ep["traj"]) for ep in data["episodes"])
            print(f"| {scenario} | {name} | {max(r['pos'] for r in rows):.3g} | {max(r['reward'] for r in rows):.3g} | "
                  f"{sum(r['events'] for r in rows)} of {steps} | "
                  f"{sum(not r['ended_same'] for r in rows)} of {len(rows)} |")


if __name__ == "__main__":
    main()
