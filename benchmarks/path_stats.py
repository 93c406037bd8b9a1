"""Where the navigation time goes: path length against speed, per method, on test cases (successful episodes).

For each policy's shipped model (or each ``--checkpoint POLICY=PATH``), runs the cases one by one and reports over
the successful episodes the navigation time, the robot's mean speed, its path length beside the start-to-end
distance, and the steps it moved slower than 0.3 m/s. A method that is slower because it detours has a longer path
at the same speed.

    python benchmarks/path_stats.py [--scenario simple] [--cases 100] [--policies sg_dqn mp_rgl lm_sarl ...]
    python benchmarks/path_stats.py --scenario complex --phase val --checkpoint dueling_dqn=runs/x/ckpt_5000.pt ...
    python benchmarks/path_stats.py --scenario complex --by-waiting --checkpoint dueling_dqn=... (every episode)
    python benchmarks/path_stats.py --scenario complex --policies mp_rgl --constant-velocity-humans

``--constant-velocity-humans`` asks whether MP-RGL's path comes from its motion predictor or from its value
network: each MP-RGL model is run twice, as trained and with its predictor replaced by LM-SARL's constant-velocity
propagation (the same value network; an analysis, not a policy anyone ships).

``--by-waiting`` asks instead whether waiting and colliding go together within one model: over every episode, the
collision rate of those that waited (at least ``--wait-steps`` steps slower than 0.3 m/s) against the others'.
A collision ends an episode early, so a colliding episode has had less time to wait: the split leans towards
"the waiting episodes collide less", and a higher collision rate among them holds despite it.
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
from sg_dqn_nav.evaluate import run_episode  # noqa: E402
from sg_dqn_nav.common.registry import TABLE_POLICIES  # noqa: E402
from sg_dqn_nav.methods import make_policy  # noqa: E402

SLOW = 0.3
"""m/s: below this a step counts as slow (the action set's lowest non-zero speed is 0.2)."""


def episode_path_stats(trajectory: list, time_step: float) -> tuple[float, float, float, float, int]:
    """One episode's (navigation time s, mean speed m/s, path length m, start-to-end distance m, slow steps).

    :param trajectory: one (robot (9,), humans (N, 5)) per step, the start included (``run_episode``'s).
    """
    positions = np.array([robot[:2] for robot, _ in trajectory])
    speeds = np.array([np.hypot(robot[2], robot[3]) for robot, _ in trajectory[1:]])  # after each step
    return ((len(trajectory) - 1) * time_step, float(speeds.mean()),
            float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum()),
            float(np.linalg.norm(positions[-1] - positions[0])), int(np.sum(speeds < SLOW)))


def episodes(policy, cfg: SimConfig, cases: int, phase: str, first_case: int):
    """Yield (outcome, ``episode_path_stats``) for each of cases ``first_case ..``, in order."""
    sim = CrowdSim(cfg)
    for case in range(first_case, first_case + cases):
        trajectory: list = []
        outcome = run_episode(sim, policy, phase, case, trajectory).outcome
        yield outcome, episode_path_stats(trajectory, cfg.time_step)


def path_stats(policy, cfg: SimConfig, cases: int, phase: str = "test", first_case: int = 0) -> dict:
    """Means over the successful episodes of cases ``first_case ..``; NaN (and successes 0) when none succeeds."""
    rows = [stats for outcome, stats in episodes(policy, cfg, cases, phase, first_case) if outcome == "success"]
    keys = ("nav_time", "speed", "path", "straight", "slow_steps")
    means = np.array(rows).mean(axis=0) if rows else np.full(len(keys), np.nan)
    return dict(successes=len(rows), **{k: float(v) for k, v in zip(keys, means)})


def waiting_and_collisions(policy, cfg: SimConfig, cases: int, phase: str = "test", first_case: int = 0,
                           wait_steps: int = 4) -> dict:
    """Every episode of cases ``first_case ..`` split by whether it waited (>= ``wait_steps`` slow steps).

    :returns: ``waited`` / ``others``: episode counts; ``waited_collisions`` / ``others_collisions``: how many of
        each collided; ``waited_rate`` / ``others_rate``: those as fractions (NaN for an empty group).
    """
    if wait_steps < 1:
        raise ValueError(f"wait_steps must be >= 1, got {wait_steps}")
    counts = {"waited": 0, "others": 0, "waited_collisions": 0, "others_collisions": 0}
    for outcome, (*_, slow_steps) in episodes(policy, cfg, cases, phase, first_case):
        group = "waited" if slow_steps >= wait_steps else "others"
        counts[group] += 1
        counts[f"{group}_collisions"] += int(outcome == "collision")
    for group in ("waited", "others"):
        counts[f"{group}_rate"] = counts[f"{group}_collisions"] / counts[group] if counts[group] else float("nan")
    return counts


def without_predictor(policy):
    """The same MP-RGL value network deciding with the humans propagated at constant velocity (LM-SARL's) instead
    of its motion predictor; a ValueError for a policy without a predictor."""
    from dataclasses import replace

    from sg_dqn_nav.methods.value_lookahead import ValueLookaheadPolicy

    if not isinstance(policy, ValueLookaheadPolicy) or policy.checkpoint.predictor is None:
        raise ValueError(f"{policy.name} has no motion predictor to replace (only mp_rgl has one)")
    return ValueLookaheadPolicy(replace(policy.checkpoint, predictor=None),
                                name=f"{policy.name} constant-velocity humans")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="simple", choices=("simple", "complex"))
    parser.add_argument("--cases", type=int, default=100)
    parser.add_argument("--first-case", type=int, default=0)
    parser.add_argument("--phase", default="test", choices=("val", "test"))
    parser.add_argument("--policies", nargs="+", default=list(TABLE_POLICIES), choices=TABLE_POLICIES)
    parser.add_argument("--by-waiting", action="store_true",
                        help="collision rate of the episodes that waited against the others' (every episode)")
    parser.add_argument("--wait-steps", type=int, default=4,
                        help="with --by-waiting: slow steps that make an episode one that waited (default 4 = 1 s)")
    parser.add_argument("--constant-velocity-humans", action="store_true",
                        help="mp_rgl only: also run each model with its motion predictor replaced by constant "
                             "velocity (where its path comes from)")
    parser.add_argument("--checkpoint", action="append", default=[], metavar="POLICY=PATH",
                        help="a checkpoint instead of the shipped models (repeatable; replaces --policies)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = SimConfig.for_scenario(args.scenario)
    runs = [(name, None) for name in args.policies]
    if args.checkpoint:
        try:
            runs = [(name, path) for name, path in (c.split("=", 1) for c in args.checkpoint)]
        except ValueError:  # a --checkpoint without '=': unpacking one item into two
            parser.error(f"--checkpoint takes POLICY=PATH, got {args.checkpoint}")
        for name, _ in runs:
            if name not in TABLE_POLICIES:
                parser.error(f"--checkpoint {name}=...: unknown policy (one of {', '.join(TABLE_POLICIES)})")
    if args.wait_steps < 1:
        parser.error(f"--wait-steps must be >= 1, got {args.wait_steps}")
    last = args.first_case + args.cases - 1
    policies = []
    for name, model in runs:  # all built before any runs: a bad checkpoint stops the script at once
        try:
            policies.append(make_policy(name, cfg, model))
        except (FileNotFoundError, ValueError) as err:  # a missing file, another policy's or scenario's checkpoint
            parser.error(str(err))
    source = "the checkpoints given" if args.checkpoint else "shipped models"
    labels = [name if model is None else f"{name} {model}" for name, model in runs]
    if args.constant_velocity_humans:
        try:
            variants = [without_predictor(policy) for policy in policies]
        except ValueError as err:  # a policy without a motion predictor
            parser.error(f"--constant-velocity-humans: {err}")
        policies = [p for pair in zip(policies, variants) for p in pair]
        labels = [lab for label in labels for lab in (label, f"{label}, constant-velocity humans")]
    if args.by_waiting:
        print(f"{args.scenario} scenario, {args.phase} cases {args.first_case}..{last}, every episode, {source}; "
              f"waited = at least {args.wait_steps} steps < {SLOW} m/s")
        print("| method | waited | their collisions | others | their collisions |")
        print("|---|---|---|---|---|")
        for label, policy in zip(labels, policies):
            w = waiting_and_collisions(policy, cfg, args.cases, args.phase, args.first_case, args.wait_steps)
            print(f"| {label} | {w['waited']} | {w['waited_collisions']} ({w['waited_rate']:.3f}) | "
                  f"{w['others']} | {w['others_collisions']} ({w['others_rate']:.3f}) |")
        return
    print(f"{args.scenario} scenario, {args.phase} cases {args.first_case}..{last}, successful episodes, {source}")
    print("| method | successes | Nav. Time (s) | mean speed (m/s) | path (m) | start-to-end (m) | "
          f"steps < {SLOW} m/s |")
    print("|---|---|---|---|---|---|---|")
    for label, policy in zip(labels, policies):
        s = path_stats(policy, cfg, args.cases, args.phase, args.first_case)
        print(f"| {label} | {s['successes']} | {s['nav_time']:.2f} | {s['speed']:.3f} | {s['path']:.2f} | "
              f"{s['straight']:.2f} | {s['slow_steps']:.1f} |")


if __name__ == "__main__":
    main()
