"""The policy interface shared by the evaluation harness, training and the ROS planner node."""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from crowd_sim_node.frames import EpisodeFrame


@runtime_checkable
class Policy(Protocol):
    """Maps one world-frame state to a world-frame velocity command.

    ``predict`` must be cheap (one decision per 0.25 s control step) and must not keep state that
    changes its answer for the same input, except through :meth:`reset` between episodes.
    """

    name: str

    def reset(self) -> None:
        """Forget everything about the previous episode."""

    def predict(self, robot: np.ndarray, humans: np.ndarray) -> np.ndarray:
        """:param robot: (9,) [px, py, vx, vy, radius, gx, gy, v_pref, theta], m, m/s, rad.
        :param humans: (N, 5) [px, py, vx, vy, radius]; N may be 0.
        :return: (2,) velocity (vx, vy) in the world frame, m/s."""


def validate_state(robot: np.ndarray, humans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Check shapes and finiteness; raise a ValueError that says what is wrong."""
    robot = np.asarray(robot, dtype=np.float64)
    humans = np.asarray(humans, dtype=np.float64)
    if robot.shape != (9,):
        raise ValueError(f"robot state must have shape (9,) [px, py, vx, vy, radius, gx, gy, v_pref, theta], "
                         f"got {robot.shape}")
    if humans.size == 0:
        humans = humans.reshape(0, 5)
    if humans.ndim != 2 or humans.shape[1] != 5:
        raise ValueError(f"human states must have shape (N, 5) [px, py, vx, vy, radius], got {humans.shape}")
    if not (np.isfinite(robot).all() and np.isfinite(humans).all()):
        raise ValueError("state contains NaN or inf (check the odometry and the crowd message)")
    return robot, humans


class EpisodeFrameTracker:
    """A policy's episode frame (:class:`crowd_sim_node.frames.EpisodeFrame`): taken from the robot's position when a
    goal first appears (the first state after :meth:`reset`, or a state whose goal differs from the last one), and
    kept until the next goal. Every policy decides in it, whatever its input frame, so that a rotated and shifted
    scene gives the rotated command; in the benchmark it is the identity."""

    def __init__(self, heading: float | None = None) -> None:
        """:param heading: if given, the robot's heading in the episode frame is replaced by it (rad): a model that
            does not read the heading of its holonomic robot was trained with this constant there
            (``SimConfig.robot_theta``), and a real robot's yaw would put the reference input out of distribution."""
        self.frame: EpisodeFrame | None = None
        self.heading = heading

    def reset(self) -> None:
        self.frame = None

    def to_episode(self, robot: np.ndarray, humans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A validated world-frame state in the current goal's episode frame (a new goal starts a new frame)."""
        if self.frame is None or not np.array_equal(self.frame.goal, robot[5:7]):
            self.frame = EpisodeFrame(robot[0:2], robot[5:7])
        robot, humans = self.frame.to_episode(robot, humans)
        if self.heading is not None and robot[8] != self.heading:
            robot = robot.copy()
            robot[8] = self.heading
        return robot, humans

    def velocity_to_world(self, velocity: np.ndarray) -> np.ndarray:
        return velocity if self.frame is None else self.frame.velocity_to_world(velocity)
