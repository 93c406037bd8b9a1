"""Human motion: centralized ORCA through the real RVO2 library (the ``pyrvo`` wheel).

One RVO2 simulator holds every human of an episode (reference code: ``CentralizedORCA``). It is
created once and reused; before every step the humans' positions and velocities are written into
it, RVO2 computes the new velocities, and the caller integrates the positions in float64. The
robot is invisible: it is never added, so humans do not yield to it.
"""
from __future__ import annotations

import math

import numpy as np
import pyrvo

from .config import OrcaConfig


def preferred_velocity(position: np.ndarray, goal: np.ndarray, unit_threshold: float = 1.0) -> np.ndarray:
    """Vector to the goal, scaled to unit length when longer than ``unit_threshold`` (m).

    Humans therefore slow down inside 1 m of their goal (reference code; not scaled by v_pref).

    :param position: (N, 2) m. :param goal: (N, 2) m. :return: (N, 2) m/s.
    """
    delta = goal - position
    norm = np.sqrt((delta * delta).sum(-1, keepdims=True))
    scale = np.where(norm > unit_threshold, 1.0 / np.where(norm > 0, norm, 1.0), 1.0)
    return delta * scale


class CentralizedOrca:
    """A reusable RVO2 simulator for one crowd; :meth:`step` returns the humans' new velocities."""

    def __init__(self, cfg: OrcaConfig, time_step: float) -> None:
        self.cfg = cfg
        self.time_step = float(time_step)
        self._sim: pyrvo.RVOSimulator | None = None
        self._radii: list[float] | None = None
        """The radii the simulator's agents were given (before padding)."""

    def _ensure(self, radii: list) -> pyrvo.RVOSimulator:
        if self._sim is not None and radii == self._radii:  # the usual step: nothing changed
            return self._sim
        padded = [float(r) + self.cfg.radius_padding for r in radii]
        if self._sim is None or self._sim.get_num_agents() != len(padded):
            c = self.cfg
            self._sim = pyrvo.RVOSimulator(
                self.time_step, c.neighbor_dist, c.max_neighbors, c.time_horizon,
                c.time_horizon_obst, 0.3, c.max_speed,
            )
            for r in padded:
                self._sim.add_agent((0.0, 0.0), c.neighbor_dist, c.max_neighbors, c.time_horizon,
                                    c.time_horizon_obst, r, c.max_speed, (0.0, 0.0))
        else:
            for i, r in enumerate(padded):
                self._sim.set_agent_radius(i, r)
        self._radii = list(radii)
        return self._sim

    def step(self, position: np.ndarray, velocity: np.ndarray, goal: np.ndarray,
             radius: np.ndarray) -> np.ndarray:
        """One ORCA step of the whole crowd.

        :param position: (N, 2) m. :param velocity: (N, 2) current velocities, m/s.
        :param goal: (N, 2) m. :param radius: (N,) m (padding is added here).
        :return: (N, 2) the velocities RVO2 chose for the coming step, m/s (float64 of RVO2's float32).
        """
        if position.shape[0] == 0:
            return np.zeros((0, 2))
        return np.array(self.step_lists(position.tolist(), velocity.tolist(), goal.tolist(), radius.tolist()),
                        dtype=np.float64)

    def step_lists(self, position: list, velocity: list, goal: list, radius: list) -> list[tuple[float, float]]:
        """:meth:`step` on Python lists (N pairs of floats, N radii), for the single-episode simulator.

        The preferred velocity is :func:`preferred_velocity`'s, computed per human with the same float
        operations in the same order (bit for bit the same).
        """
        n = len(position)
        if n == 0:
            return []
        sim = self._ensure(radius)
        threshold = self.cfg.pref_unit_threshold
        for i in range(n):
            (px, py), (gx, gy) = position[i], goal[i]
            dx, dy = gx - px, gy - py
            norm = math.sqrt(dx * dx + dy * dy)
            if norm > threshold:
                scale = 1.0 / norm
                dx, dy = dx * scale, dy * scale
            sim.set_agent_position(i, position[i])
            sim.set_agent_velocity(i, velocity[i])
            sim.set_agent_pref_velocity(i, (dx, dy))
        sim.do_step()
        return [sim.get_agent_velocity(i).to_tuple() for i in range(n)]
