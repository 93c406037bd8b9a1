"""Social-navigation metrics of one episode, beside the paper's (what robot people read): from the robot's and the
humans' states at every step, so that an evaluation and a recorded bag give the same numbers.

Per episode, from the T + 1 states s_0 .. s_T (s_0 the start, s_t after step t; time step dt):

- ``min_distance_m``: the smallest distance between the robot's and a human's boundary over the states
  (centre distance minus both radii), m; inf without humans.
- ``personal_space_0.5_s``, ``personal_space_1.2_s``: time with a human's boundary within 0.5 m / 1.2 m of the
  robot's (proxemics' intimate and personal zones, measured between the bodies), counted over s_1 .. s_T, s.
- ``min_ttc_s``: the smallest time to collision over the states: robot and each human continuing at their current
  velocities, the first time their boundaries touch (0 when they already overlap), s; inf when none would.
- ``path_length_m``: the robot's path, sum of |p_t - p_{t-1}|, m; ``path_ratio``: path length over the straight
  start-goal distance (1 = a straight run to the goal).
- ``path_irregularity_rad``: the mean angle between the robot's velocity over a step and the direction from its
  position to the goal at the step's start, over the steps it moves, rad (0 = always heading for the goal).
- ``mean_abs_acceleration``, ``mean_abs_jerk``: the mean magnitude of the change of the commanded velocity per
  step over dt (m/s^2), and of that acceleration's change over dt (m/s^3), from the robot's velocity at rest at
  s_0.
"""
from __future__ import annotations

import math

import numpy as np

PERSONAL_SPACES_M = (0.5, 1.2)
SOCIAL_KEYS = ("min_distance_m", "personal_space_0.5_s", "personal_space_1.2_s", "min_ttc_s", "path_length_m",
               "path_ratio", "path_irregularity_rad", "mean_abs_acceleration", "mean_abs_jerk")
COUNTED_KEYS = ("min_ttc_s", "min_distance_m")
"""The metrics that can be infinite (no human in reach; no human): their means say over how many episodes."""


def social_metrics(robot_xy: np.ndarray, robot_vel: np.ndarray, humans: np.ndarray, robot_radius: float,
                   goal, time_step: float) -> dict[str, float]:
    """The metrics above for one episode.

    :param robot_xy: (T + 1, 2) robot positions, m. :param robot_vel: (T + 1, 2) its velocity in each state
        (the command of the step that led there; 0 at s_0), m/s.
    :param humans: (T + 1, N, 5) [px, py, vx, vy, radius] per state (N may be 0).
    :param goal: (2,) m. :param time_step: s.
    """
    p = np.asarray(robot_xy, dtype=np.float64)
    v = np.asarray(robot_vel, dtype=np.float64)
    h = np.asarray(humans, dtype=np.float64).reshape(p.shape[0], -1, 5)
    if p.ndim != 2 or p.shape[1] != 2 or v.shape != p.shape or p.shape[0] < 2:
        raise ValueError(f"need (T + 1, 2) positions and velocities with T >= 1, got {p.shape} and {v.shape}")
    dt = float(time_step)
    out: dict[str, float] = {}
    rel = h[:, :, 0:2] - p[:, None, :]  # (T + 1, N, 2) human relative to robot
    reach = robot_radius + h[:, :, 4]
    gap = np.linalg.norm(rel, axis=-1) - reach  # boundary distance
    nearest = gap.min(axis=1) if gap.shape[1] else np.full(p.shape[0], np.inf)
    out["min_distance_m"] = float(nearest.min())
    for d in PERSONAL_SPACES_M:
        out[f"personal_space_{d}_s"] = float((nearest[1:] < d).sum() * dt)
    out["min_ttc_s"] = _min_time_to_collision(rel, h[:, :, 2:4] - v[:, None, :], reach)
    steps = np.diff(p, axis=0)
    length = float(np.linalg.norm(steps, axis=-1).sum())
    out["path_length_m"] = length
    straight = float(np.linalg.norm(np.asarray(goal, dtype=np.float64) - p[0]))
    out["path_ratio"] = length / straight if straight > 0 else math.nan
    to_goal = np.asarray(goal, dtype=np.float64) - p[:-1]
    moving = np.linalg.norm(v[1:], axis=-1) > 1e-9
    if moving.any():
        angle = np.arctan2(v[1:, 1], v[1:, 0]) - np.arctan2(to_goal[:, 1], to_goal[:, 0])
        out["path_irregularity_rad"] = float(np.abs(np.arctan2(np.sin(angle), np.cos(angle)))[moving].mean())
    else:
        out["path_irregularity_rad"] = math.nan
    acceleration = np.diff(v, axis=0) / dt  # (T, 2), from rest at s_0
    out["mean_abs_acceleration"] = float(np.linalg.norm(acceleration, axis=-1).mean())
    jerk = np.diff(acceleration, axis=0) / dt
    out["mean_abs_jerk"] = float(np.linalg.norm(jerk, axis=-1).mean()) if len(jerk) else math.nan
    return out


def episode_social_metrics(robots: np.ndarray, humans: np.ndarray, time_step: float) -> dict[str, float]:
    """:func:`social_metrics` of an episode's states as the simulator gives them: robot (T + 1, 9) [px, py, vx, vy,
    radius, gx, gy, ...] (its velocities the commands that led to each state), humans (T + 1, N, 5)."""
    robots = np.asarray(robots, dtype=np.float64)
    return social_metrics(robots[:, 0:2], robots[:, 2:4], humans, float(robots[0, 4]), robots[0, 5:7], time_step)


def _min_time_to_collision(rel: np.ndarray, rel_vel: np.ndarray, reach: np.ndarray) -> float:
    """min over states and humans of the first tau >= 0 with |rel + rel_vel tau| = reach (0 if overlapping)."""
    if rel.shape[1] == 0:
        return math.inf
    a = (rel_vel ** 2).sum(-1)
    b = 2.0 * (rel * rel_vel).sum(-1)
    c = (rel ** 2).sum(-1) - reach ** 2
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
    hits = (disc >= 0) & (a > 0) & (tau >= 0)
    ttc = np.where(c <= 0, 0.0, np.where(hits, tau, np.inf))
    return float(ttc.min())


def mean_social_metrics(per_episode: list[dict[str, float]]) -> dict[str, float]:
    """Each metric's mean over the episodes whose value is finite (NaN if none is); ``*_episodes`` counts them for
    the two that can be infinite (no human in reach: ``min_ttc_s``; no human: ``min_distance_m``)."""
    out: dict[str, float] = {}
    for key in SOCIAL_KEYS:
        values = np.array([e[key] for e in per_episode], dtype=np.float64)
        finite = values[np.isfinite(values)]
        out[key] = float(finite.mean()) if finite.size else math.nan
        if key in COUNTED_KEYS:
            out[f"{key}_episodes"] = int(finite.size)
    return out


def format_social(social: dict[str, float]) -> str:
    """One line of a run's mean social-navigation metrics (what ``evaluate`` and ``bag-metrics`` print)."""
    return (f"social (episode means): min distance {social['min_distance_m']:.2f} m, personal space "
            f"{social['personal_space_0.5_s']:.1f} s within 0.5 m / {social['personal_space_1.2_s']:.1f} s within "
            f"1.2 m, min time to collision {social['min_ttc_s']:.2f} s ({social['min_ttc_s_episodes']} episodes on a "
            f"collision course), path {social['path_length_m']:.2f} m ({social['path_ratio']:.3f} x straight), "
            f"irregularity {social['path_irregularity_rad']:.3f} rad, |acceleration| "
            f"{social['mean_abs_acceleration']:.2f} m/s^2, |jerk| {social['mean_abs_jerk']:.2f} m/s^3")
