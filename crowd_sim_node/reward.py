"""The one reward function of the project, used by the simulator and by the planner's rollouts.

It works on numpy arrays and on torch tensors alike (the planner calls it on batched tensors), with
any leading batch shape. Collision and discomfort use the *continuous closest approach* over the
step: the distance from the origin to the segment of the human's motion relative to the robot,
minus both radii (reference code, not the paper's position test at t).
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from .config import RewardConfig


def _xp(x: Any):
    """numpy or torch, whichever owns ``x`` (torch is imported only when a tensor is passed)."""
    if type(x).__module__.startswith("torch"):
        import torch

        return torch
    return np


def closest_approach(rel_start, rel_end):
    """Distance from the origin to the segment ``rel_start -> rel_end``.

    :param rel_start: (..., 2) human position minus robot position at the start of the step, m.
    :param rel_end: (..., 2) the same at the end of the step, m.
    :return: (...) the minimum centre distance over the step (linear relative motion), m.
    """
    xp = _xp(rel_start)
    seg = rel_end - rel_start
    seg_len2 = (seg * seg).sum(-1)
    # Projection of the origin on the segment, clipped to [0, 1]; a zero-length segment projects on t = 0.
    moving = seg_len2 > 0
    safe_len2 = xp.where(moving, seg_len2, 1.0)  # scalar fill: the same values as a filled array, fewer ops
    t = xp.clip(-(rel_start * seg).sum(-1) / safe_len2, 0.0, 1.0)
    t = xp.where(moving, t, 0.0)
    closest = rel_start + t[..., None] * seg
    return xp.sqrt((closest * closest).sum(-1))


class StepReward(NamedTuple):
    """Reward of a batch of transitions; every field has the batch shape (...)."""

    reward: Any
    """Reward on the configured scale (x10 by default); collision takes precedence over success."""
    shaping: Any
    """The non-terminal part: progress + discomfort (what a timeout step receives)."""
    collision: Any
    """bool: the closest approach to some human was below the sum of radii."""
    reached_goal: Any
    """bool: the end-of-step position is within the goal radius (whether or not it also collided)."""
    min_separation: Any
    """Closest approach minus radii over all humans, m (+inf without humans)."""


def compute_reward(
    robot_pos,
    robot_next_pos,
    goal,
    robot_radius,
    human_pos,
    human_next_pos,
    human_radius,
    cfg: RewardConfig,
    human_mask=None,
) -> StepReward:
    """Reward of one step for a batch of robots (no timeout: the caller decides that).

    :param robot_pos: (..., 2) robot position at t, m.
    :param robot_next_pos: (..., 2) robot position at t+1, m.
    :param goal: (..., 2) robot goal, m.
    :param robot_radius: scalar or (...), m.
    :param human_pos: (..., N, 2) human positions at t, m.
    :param human_next_pos: (..., N, 2) human positions at t+1 (the simulator: p_t + v_{t+1} dt), m.
    :param human_radius: (..., N) human radii, m.
    :param cfg: reward constants.
    :param human_mask: optional (..., N) bool, False for padding humans (ignored).
    :return: :class:`StepReward`. Terminal terms: collision penalty takes precedence over success.
    """
    xp = _xp(robot_pos)
    rel_start = human_pos - robot_pos[..., None, :]
    rel_end = human_next_pos - robot_next_pos[..., None, :]
    if not isinstance(robot_radius, (int, float)):
        robot_radius = robot_radius[..., None]  # batch shape (...) -> (..., 1) against the humans axis
    separation = closest_approach(rel_start, rel_end) - human_radius - robot_radius
    inf = float("inf")
    if human_mask is not None:
        separation = xp.where(human_mask, separation, inf)
    if separation.shape[-1] > 0:
        min_sep = xp.amin(separation, -1)
    else:
        min_sep = xp.full_like(robot_pos[..., 0], inf)
    collision = min_sep < 0
    below = separation < cfg.discomfort_dist
    discomfort = xp.where(below, cfg.discomfort_factor * (separation - cfg.discomfort_dist), 0.0).sum(-1)

    dist_before = xp.sqrt(((robot_pos - goal) ** 2).sum(-1))
    dist_after = xp.sqrt(((robot_next_pos - goal) ** 2).sum(-1))
    reached_goal = dist_after < cfg.goal_radius
    progress = cfg.progress_weight * (dist_before - dist_after)

    terminal = xp.where(collision, cfg.collision_penalty, xp.where(reached_goal, cfg.success_reward, 0.0))
    shaping = progress + discomfort
    return StepReward(shaping + terminal, shaping, collision, reached_goal, min_sep)


def compute_reward_one(robot_pos: tuple[float, float], robot_next_pos: tuple[float, float],
                       goal: tuple[float, float], robot_radius: float, human_pos: list, human_next_pos: list,
                       human_radius: list, cfg: RewardConfig) -> StepReward:
    """:func:`compute_reward` for one robot on Python floats: the single-episode simulator's form.

    The same float operations in the same order as the array form, so the result is bit for bit the same
    (``test_reward.py`` checks it); numpy's per-call overhead is most of a small crowd's step otherwise.

    :param robot_pos, robot_next_pos, goal: (x, y) m. :param robot_radius: m.
    :param human_pos, human_next_pos: N (x, y) pairs, m. :param human_radius: N radii, m.
    :return: :class:`StepReward` of Python scalars.
    """
    rx, ry = robot_pos
    nx, ny = robot_next_pos
    separations = []
    for (hx, hy), (hnx, hny), r_h in zip(human_pos, human_next_pos, human_radius):
        sx, sy = hx - rx, hy - ry  # rel_start
        ex, ey = hnx - nx, hny - ny  # rel_end
        dx, dy = ex - sx, ey - sy  # seg
        seg_len2 = dx * dx + dy * dy
        if seg_len2 > 0:
            t = -(sx * dx + sy * dy) / seg_len2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        else:
            t = 0.0
        cx, cy = sx + t * dx, sy + t * dy
        separations.append(math.sqrt(cx * cx + cy * cy) - r_h - robot_radius)
    min_sep = min(separations) if separations else float("inf")
    terms = [cfg.discomfort_factor * (sep - cfg.discomfort_dist) for sep in separations if sep < cfg.discomfort_dist]
    if len(terms) > 1:  # numpy's summation order over all N (zeros included), exactly
        sep = np.array(separations)
        discomfort = float(np.where(sep < cfg.discomfort_dist, cfg.discomfort_factor * (sep - cfg.discomfort_dist),
                                    0.0).sum())
    else:
        discomfort = terms[0] if terms else 0.0
    gx, gy = goal
    bx, by, ax, ay = rx - gx, ry - gy, nx - gx, ny - gy
    dist_before = math.sqrt(bx * bx + by * by)
    dist_after = math.sqrt(ax * ax + ay * ay)
    reached_goal = dist_after < cfg.goal_radius
    collision = min_sep < 0
    progress = cfg.progress_weight * (dist_before - dist_after)
    terminal = cfg.collision_penalty if collision else (cfg.success_reward if reached_goal else 0.0)
    shaping = progress + discomfort
    return StepReward(shaping + terminal, shaping, collision, reached_goal, min_sep)
