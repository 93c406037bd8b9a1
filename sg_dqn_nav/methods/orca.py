"""The ORCA robot baseline (reference code ``policy/orca.py: ORCA``, paper Table I/II row 1).

A per-robot RVO2 simulator: the robot (radius + 0.01) among the humans, whose radii are padded by
``safety_space`` (0.2 m: the paper's "pedestrians' radii set by d_s = 0.2") and whose preferred
velocities are zero because their goals are unknown. The output is RVO2's continuous velocity.
"""
from __future__ import annotations

import numpy as np
import pyrvo

from crowd_sim_node.config import TIME_STEP, OrcaConfig, SimConfig
from crowd_sim_node.orca import preferred_velocity

from ..common.policy import EpisodeFrameTracker, validate_state


class OrcaPolicy:
    name = "orca"

    def __init__(self, time_step: float = TIME_STEP, safety_space: float = 0.2,
                 orca: OrcaConfig | None = None) -> None:
        self.cfg = orca or OrcaConfig()
        self.time_step = time_step
        self.safety_space = safety_space
        self._sim: pyrvo.RVOSimulator | None = None
        self.episode_frame = EpisodeFrameTracker()
        """ORCA decides in the episode frame too (the same contract as every policy; RVO2 itself has no preferred
        direction, so this changes its answer only by rounding)."""

    def reset(self) -> None:
        self._sim = None
        self.episode_frame.reset()

    def predict(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        robot, humans = self.episode_frame.to_episode(*validate_state(robot, humans))
        return self.episode_frame.velocity_to_world(self._decide(robot, humans))

    def _decide(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        c = self.cfg
        n = humans.shape[0]
        if self._sim is None or self._sim.get_num_agents() != n + 1:
            sim = pyrvo.RVOSimulator(self.time_step, c.neighbor_dist, c.max_neighbors, c.time_horizon,
                                     c.time_horizon_obst, 0.3, c.max_speed)
            sim.add_agent((0.0, 0.0), c.neighbor_dist, c.max_neighbors, c.time_horizon,
                          c.time_horizon_obst, 0.3, float(robot[7]), (0.0, 0.0))
            for _ in range(n):
                sim.add_agent((0.0, 0.0), c.neighbor_dist, c.max_neighbors, c.time_horizon,
                              c.time_horizon_obst, 0.3, c.max_speed, (0.0, 0.0))
            self._sim = sim
        sim = self._sim
        sim.set_agent_position(0, robot[0:2].tolist())
        sim.set_agent_velocity(0, robot[2:4].tolist())
        sim.set_agent_radius(0, float(robot[4]) + c.radius_padding)
        sim.set_agent_max_speed(0, float(robot[7]))
        pref = preferred_velocity(robot[None, 0:2], robot[None, 5:7], c.pref_unit_threshold)[0]
        sim.set_agent_pref_velocity(0, pref.tolist())
        for i, h in enumerate(humans.tolist(), start=1):
            sim.set_agent_position(i, h[0:2])
            sim.set_agent_velocity(i, h[2:4])
            sim.set_agent_radius(i, h[4] + c.radius_padding + self.safety_space)
            sim.set_agent_pref_velocity(i, (0.0, 0.0))
        sim.do_step()
        return np.array(sim.get_agent_velocity(0).to_tuple(), dtype=np.float64)


def make_policy(cfg: SimConfig, model=None, planning_depth: int | None = None, planning_width: int | None = None,
                terminal_mask: bool | None = None) -> OrcaPolicy:
    """ORCA with the simulator's time step and RVO2 settings; it learns nothing, so it takes no model (the planning
    arguments do not apply and are ignored)."""
    if model:
        raise ValueError("policy 'orca' takes no --model")
    return OrcaPolicy(time_step=cfg.time_step, orca=cfg.orca)
