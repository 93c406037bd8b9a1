"""Deterministic test/val/train cases: the initial crowd and the humans' new goals.

A phase and a case id fully determine an episode: :func:`case_rng` seeds a dedicated
``numpy.random.Generator`` from (phase, case id), and every random draw of that episode (the initial
crowd, every later re-goal) comes from it. Phases never share a stream, so train, val and test crowds
never coincide (the reference code leaks 1000 test configurations into training).

``SimConfig.case_seeds='reference'`` draws instead from the reference code's stream, ``RandomState(base + case)``
in the same order (per circle human and try: angle, x noise, y noise; per square human: side, start tries, goal
tries; then every new goal in step and human order): the paper's own test crowds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import PHASES, SimConfig

_SEED_SALT = 0x5D9_D0_2021  # a fixed project constant, so our cases are ours and stay stable across releases

#: The paper's protocol: 100 validation cases and 1000 test cases.
PROTOCOL_CASES = {"val": 100, "test": 1000}


#: The reference code's numpy seed of case k is base + k (``crowd_sim.py`` reset; its case counters wrap at the
#: 100 val and 1000 test cases, ours do not).
REFERENCE_SEED_BASES = {"train": 2010, "val": 10, "test": 2100}


def case_rng(phase: str, case_id: int, case_seeds: str = "ours") -> np.random.Generator | np.random.RandomState:
    """The episode's own generator; distinct for every (phase, case id) ('ours'), or the reference code's
    ``RandomState(base + case)`` ('reference')."""
    if phase not in PHASES:
        raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
    if not isinstance(case_id, (int, np.integer)) or case_id < 0:
        raise ValueError(f"case id must be a non-negative integer, got {case_id!r}")
    if case_seeds == "reference":
        return np.random.RandomState(REFERENCE_SEED_BASES[phase] + int(case_id))
    seq = np.random.SeedSequence([_SEED_SALT, PHASES.index(phase), int(case_id)])
    return np.random.Generator(np.random.PCG64(seq))


def crowd_rng(seed: int) -> np.random.Generator:
    """The generator of an episode started from a given crowd (``reset_to``): it draws only the
    humans' new goals. Its stream is disjoint from every (phase, case id) stream."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seq = np.random.SeedSequence([_SEED_SALT, len(PHASES), int(seed)])
    return np.random.Generator(np.random.PCG64(seq))


@dataclass
class Crowd:
    """Initial humans of a case: arrays of shape (N, 2) / (N,) in the world frame (m)."""

    position: np.ndarray
    goal: np.ndarray
    radius: np.ndarray


def _too_close(point: np.ndarray, others: list[np.ndarray], radius: float, other_radii: list[float],
               margin: float) -> bool:
    for other, r in zip(others, other_radii):
        if math.hypot(point[0] - other[0], point[1] - other[1]) < radius + r + margin:
            return True
    return False


def sample_circle_human(rng: np.random.Generator, cfg: SimConfig, positions: list, goals: list,
                        radii: list) -> tuple[np.ndarray, np.ndarray]:
    """Start on the circle plus +-noise; goal = antipode of the noisy start; 0.8 m rejection
    against every existing agent's position *and* goal (robot included)."""
    r_h = cfg.human_radius
    while True:
        angle = rng.random() * 2 * math.pi
        noise = (rng.random(2) - 0.5) * 2 * cfg.start_noise * cfg.human_v_pref
        start = np.array([cfg.circle_radius * math.cos(angle), cfg.circle_radius * math.sin(angle)]) + noise
        if not (_too_close(start, positions, r_h, radii, cfg.reward.discomfort_dist)
                or _too_close(start, goals, r_h, radii, cfg.reward.discomfort_dist)):
            return start, -start


def sample_square_human(rng: np.random.Generator, cfg: SimConfig, positions: list, goals: list,
                        radii: list) -> tuple[np.ndarray, np.ndarray]:
    """Start on a random half of the square, goal on the other half; starts rejected within 0.8 m
    of any agent's position, goals within 0.8 m of any agent's goal (reference code)."""
    r_h, half, margin = cfg.human_radius, cfg.square_width / 2, cfg.reward.discomfort_dist
    sign = -1.0 if rng.random() > 0.5 else 1.0
    while True:
        start = np.array([rng.random() * half * sign, (rng.random() - 0.5) * cfg.square_width])
        if not _too_close(start, positions, r_h, radii, margin):
            break
    while True:
        goal = np.array([rng.random() * half * -sign, (rng.random() - 0.5) * cfg.square_width])
        if not _too_close(goal, goals, r_h, radii, margin):
            return start, goal


def generate_crowd(rng: np.random.Generator, cfg: SimConfig) -> Crowd:
    """The initial crowd: ``circle_humans`` circle-crossing humans first, then the square-crossing ones."""
    positions = [np.asarray(cfg.robot_start, float)]
    goals = [np.asarray(cfg.robot_goal, float)]
    radii = [cfg.robot_radius]
    for i in range(cfg.human_num):
        sampler = sample_circle_human if i < cfg.circle_humans else sample_square_human
        start, goal = sampler(rng, cfg, positions, goals, radii)
        positions.append(start)
        goals.append(goal)
        radii.append(cfg.human_radius)
    n = cfg.human_num
    return Crowd(
        position=np.array(positions[1:], float).reshape(n, 2),
        goal=np.array(goals[1:], float).reshape(n, 2),
        radius=np.full(n, cfg.human_radius),
    )


def sample_new_goal(rng: np.random.Generator, cfg: SimConfig, all_goals: list, all_radii: list) -> np.ndarray:
    """A re-goal for a non-stop human, rejected within 0.8 m of any agent's goal (its own old goal
    and the robot's included). 'circle' (code): on the circle plus noise; 'square' (paper): uniform
    in the square."""
    r_h, margin = cfg.human_radius, cfg.reward.discomfort_dist
    while True:
        if cfg.regoal_rule == "circle":
            angle = rng.random() * 2 * math.pi
            noise = (rng.random(2) - 0.5) * 2 * cfg.start_noise * cfg.human_v_pref
            goal = np.array([cfg.circle_radius * math.cos(angle), cfg.circle_radius * math.sin(angle)]) + noise
        else:
            goal = (rng.random(2) - 0.5) * cfg.square_width
        if not _too_close(goal, all_goals, r_h, all_radii, margin):
            return goal
