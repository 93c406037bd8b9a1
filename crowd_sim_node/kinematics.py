"""The robot's kinematics (``SimConfig.robot_kinematics``): how a commanded velocity moves it in one step.

- **holonomic** (the paper's): the robot takes the commanded velocity at once (speeds above v_pref scaled down).
- **unicycle** (a differential-drive base, SG-D3QN's unicycle robot): it drives along its heading. A commanded
  velocity (vx, vy) is followed as a turn towards its direction, clipped to +- ``rotation_constraint``, then the
  commanded speed along the new heading; a stop keeps the heading. Every unicycle action (a speed and a turn
  relative to the heading, :func:`crowd_sim_node.frames.action_table`) is such a velocity, followed exactly.

Works on numpy arrays and torch tensors with any leading batch shape.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .reward import _xp

MOVING_SPEED = 1e-9
"""m/s: a commanded speed at or below it is a stop (the heading stays)."""


def wrap_angle(angle):
    """Angles wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def rotate_xy(points, angle: float) -> np.ndarray:
    """Points or vectors (..., 2) turned counter-clockwise by ``angle`` rad (float64)."""
    c, s = math.cos(angle), math.sin(angle)
    p = np.asarray(points, dtype=np.float64)
    return np.stack([c * p[..., 0] - s * p[..., 1], s * p[..., 0] + c * p[..., 1]], axis=-1)


def unicycle_step(velocity, theta, rotation_constraint: float):
    """How a unicycle robot with heading ``theta`` (...,) rad follows the commanded velocities (..., 2) m/s for one
    step: (velocity it drives (..., 2), its new heading (...,))."""
    xp = _xp(velocity)
    speed = xp.sqrt(velocity[..., 0] ** 2 + velocity[..., 1] ** 2)
    turn = wrap_angle(xp.arctan2(velocity[..., 1], velocity[..., 0]) - theta)
    turn = xp.clip(turn, -rotation_constraint, rotation_constraint)
    moving = speed > MOVING_SPEED
    heading = xp.where(moving, wrap_angle(theta + turn), theta)
    driven = xp.stack([speed * xp.cos(heading), speed * xp.sin(heading)], -1)
    return xp.where(moving[..., None], driven, xp.zeros_like(velocity)), heading


@dataclass(frozen=True)
class RobotKinematics:
    """A robot's kinematics as the learned side needs them: how its action table lies in a state's frame and how a
    velocity moves it (the planner's successors, the policies' commands)."""

    kind: str = "holonomic"
    """``SimConfig.robot_kinematics``."""
    rotation_constraint: float = math.pi
    """``SimConfig.rotation_constraint``, rad (unicycle)."""

    @classmethod
    def of(cls, cfg) -> "RobotKinematics":
        """The kinematics of a ``SimConfig``'s robot."""
        return cls(cfg.robot_kinematics, cfg.rotation_constraint)

    @property
    def unicycle(self) -> bool:
        return self.kind == "unicycle"

    def action_velocities(self, actions, robot):
        """Action-table rows (..., 2) as velocities in the frame the robot state (..., 9) (broadcast against the
        rows' leading shape) is expressed in: the rows themselves for a holonomic robot (its table is in the planning
        frame), the rows turned by the robot's heading (slot 8) for a unicycle one (its table is relative to the
        heading)."""
        if not self.unicycle:
            return actions
        xp = _xp(robot)
        c, s = xp.cos(robot[..., 8]), xp.sin(robot[..., 8])
        vx, vy = actions[..., 0], actions[..., 1]
        return xp.stack([vx * c - vy * s, vx * s + vy * c], -1)

    def follow(self, velocity, theta):
        """(velocity driven (..., 2), heading after the step (...,)) for commanded velocities and headings."""
        if not self.unicycle:
            return velocity, theta
        return unicycle_step(velocity, theta, self.rotation_constraint)


HOLONOMIC = RobotKinematics()
