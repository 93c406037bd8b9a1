"""The frames a learned policy plans in, and the 81-action space.

- **goal** (``input_frame='goal'``, our default): the goal-aligned robot-centric frame (paper §II-A). The robot
  sits at the origin and the x axis points from the robot to its goal, re-rotated every step; every position,
  velocity and heading is rotated into it, and the 16 action headings are relative to the goal direction.
- **reference** (``input_frame='reference'``): as the authors' code. States stay in the world axes of the
  episode frame (:class:`EpisodeFrame`; the simulator's own world in the benchmark), the 16 action headings are
  fixed in those axes, and each network applies the reference code's own input transform to them
  (:func:`translated_no_rotation` for a Q or MP-RGL value graph, none for an environment model).

Works on numpy arrays and torch tensors with any leading batch shape.
"""
from __future__ import annotations

import math

import numpy as np

from .kinematics import HOLONOMIC, RobotKinematics
from .reward import _xp

N_HEADINGS = 16
N_SPEEDS = 5
N_ACTIONS = 1 + N_HEADINGS * N_SPEEDS


def goal_angle(robot):
    """Angle of the robot-to-goal vector in the world frame, rad. :param robot: (..., 9)."""
    xp = _xp(robot)
    return xp.arctan2(robot[..., 6] - robot[..., 1], robot[..., 5] - robot[..., 0])


def to_goal_frame(robot, humans):
    """Transform a world-frame state into the goal-aligned robot-centric frame.

    :param robot: (..., 9) [px, py, vx, vy, radius, gx, gy, v_pref, theta], world frame.
    :param humans: (..., N, 5) [px, py, vx, vy, radius], world frame.
    :return: (robot', humans') of the same shapes: robot' = [0, 0, vx', vy', radius, d_goal, 0,
        v_pref, theta - goal_angle wrapped to (-pi, pi]]; humans' = [px', py', vx', vy', radius] relative to the robot.
    """
    xp = _xp(robot)
    angle = goal_angle(robot)
    cos, sin = xp.cos(angle), xp.sin(angle)

    def rot(x, y, c, s):
        return x * c + y * s, -x * s + y * c

    vx, vy = rot(robot[..., 2], robot[..., 3], cos, sin)
    d_goal = xp.sqrt((robot[..., 5] - robot[..., 0]) ** 2 + (robot[..., 6] - robot[..., 1]) ** 2)
    zeros = xp.zeros_like(vx)
    heading = robot[..., 8] - angle
    heading = xp.arctan2(xp.sin(heading), xp.cos(heading))  # wrapped to (-pi, pi]
    robot_t = xp.stack([zeros, zeros, vx, vy, robot[..., 4], d_goal, zeros, robot[..., 7], heading], -1)
    c, s = cos[..., None], sin[..., None]
    px, py = rot(humans[..., 0] - robot[..., None, 0], humans[..., 1] - robot[..., None, 1], c, s)
    hvx, hvy = rot(humans[..., 2], humans[..., 3], c, s)
    humans_t = xp.stack([px, py, hvx, hvy, humans[..., 4]], -1)
    return robot_t, humans_t


def action_table(v_pref: float = 1.0, kinematics: str = "holonomic", rotation_constraint: float = math.pi
                 ) -> np.ndarray:
    """The 81 actions as velocities, (81, 2) m/s: in the goal-aligned frame for a holonomic robot, relative to the
    robot's heading for a unicycle one (:func:`action_velocities` turns them into the state's frame).

    Index 0 = stop; index = heading * 5 + speed + 1 for 16 headings and linear speeds (speed + 1) / 5 * v_pref
    (reference code order). Holonomic: headings 0, 22.5, ..., 337.5 deg from the goal direction. Unicycle: turns
    ``linspace(-rotation_constraint, rotation_constraint, 16)`` from the heading (SG-D3QN's unicycle action space;
    with pi, the turns -pi and pi are the same heading, as there).
    """
    table = np.zeros((N_ACTIONS, 2))
    if kinematics == "unicycle":
        headings = np.linspace(-rotation_constraint, rotation_constraint, N_HEADINGS)
    else:
        headings = np.linspace(0, 2 * math.pi, N_HEADINGS, endpoint=False)
    for i, h in enumerate(headings):
        for j in range(N_SPEEDS):
            speed = (j + 1) / N_SPEEDS * v_pref
            table[i * N_SPEEDS + j + 1] = (speed * math.cos(h), speed * math.sin(h))
    return table


def sim_action_table(cfg) -> np.ndarray:
    """:func:`action_table` of a ``SimConfig``'s robot (its v_pref, kinematics and rotation constraint)."""
    return action_table(cfg.robot_v_pref, cfg.robot_kinematics, cfg.rotation_constraint)


def goal_frame_to_world(velocity, robot):
    """Rotate goal-frame velocities (..., 2) back to the world frame for the robot state (..., 9)."""
    xp = _xp(robot)
    angle = goal_angle(robot)
    c, s = xp.cos(angle), xp.sin(angle)
    vx, vy = velocity[..., 0], velocity[..., 1]
    return xp.stack([vx * c - vy * s, vx * s + vy * c], -1)


#: The input frames of the learned policies (``TrainConfig.input_frame``): 'goal' (every network sees the goal-aligned
#: frame, actions relative to the goal), 'reference' (each network's input as in the reference code, actions fixed
#: in the episode frame), and 'translated' (MP-RGL only, an earlier diagnostic: goal-frame states and actions, the
#: value graph fed the reference code's translated input).
INPUT_FRAMES = ("goal", "reference", "translated")


def to_planning_frame(robot, humans, input_frame: str):
    """The world-frame state in the frame a policy of ``input_frame`` stores and plans in: the goal-aligned frame,
    or for 'reference' the world frame itself (the reference code's replay memory holds raw world states)."""
    if input_frame == "reference":
        return robot, humans
    return to_goal_frame(robot, humans)


def planning_frame_to_world(velocity, robot, input_frame: str):
    """Velocities (..., 2) of the planning frame of ``input_frame`` (:func:`to_planning_frame`) in the world frame,
    for the world-frame robot state (..., 9)."""
    if input_frame == "reference":
        return velocity
    return goal_frame_to_world(velocity, robot)


def actions_to_world(actions, robot, input_frame: str, kinematics: RobotKinematics = HOLONOMIC):
    """Action-table rows (..., 2) of a policy of ``input_frame`` as world-frame velocities for the world-frame robot
    state (..., 9): a holonomic table lies in the planning frame (:func:`planning_frame_to_world`), a unicycle one
    relative to the heading (turned by the world heading, whatever the planning frame)."""
    if kinematics.unicycle:
        return kinematics.action_velocities(actions, robot)
    return planning_frame_to_world(actions, robot, input_frame)


def translated_no_rotation(robot, humans):
    """The reference code's ``trans_no_rotation`` (``value_estimator.py`` @29957a2) of a world-frame state: what its
    Q network (SG-DQN, dueling DQN) and MP-RGL's value graph are fed.

    :param robot: (..., 9) [px, py, vx, vy, radius, gx, gy, v_pref, theta], world frame.
    :param humans: (..., N, 5) world frame.
    :return: robot' = [theta, theta, vx, vy, radius, d_goal, atan2(gy - py, gx - px), v_pref, theta] (world
        axes; theta in the position slots is the code's), humans' = [px - px_r, py - py_r, vx, vy, radius].
    """
    xp = _xp(robot)
    d_goal = xp.sqrt((robot[..., 5] - robot[..., 0]) ** 2 + (robot[..., 6] - robot[..., 1]) ** 2)
    theta = robot[..., 8]
    robot_t = xp.stack([theta, theta, robot[..., 2], robot[..., 3], robot[..., 4], d_goal, goal_angle(robot),
                        robot[..., 7], theta], -1)
    px = humans[..., 0] - robot[..., None, 0]
    py = humans[..., 1] - robot[..., None, 1]
    humans_t = xp.stack([px, py, humans[..., 2], humans[..., 3], humans[..., 4]], -1)
    return robot_t, humans_t


class EpisodeFrame:
    """The world turned once per goal: the origin at the midpoint of the robot's position when the goal arrived and
    the goal, the +y axis from that position to the goal (the benchmark's own world: start (0, -4), goal (0, 4)).

    A model trained in the benchmark's world sees every goal, in any direction and at any place, as a training
    goal, while the robot's drift off its start-goal line stays visible (a per-step goal frame re-rotates it away).
    In the benchmark it is the identity, exactly: :meth:`to_episode` and :meth:`velocity_to_world` return their
    inputs unchanged.
    """

    def __init__(self, start, goal) -> None:
        """:param start: (2,) the robot's world position when the goal arrived, m. :param goal: (2,) m."""
        start, goal = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
        self.goal = goal.copy()
        self.origin = (start + goal) / 2
        # the rotation that takes the start-goal direction onto +y
        self.angle = math.pi / 2 - math.atan2(goal[1] - start[1], goal[0] - start[0])
        self.identity = self.angle == 0.0 and not self.origin.any()
        self._c, self._s = math.cos(self.angle), math.sin(self.angle)

    def _rotate(self, x, y, sign: float = 1.0):
        c, s = self._c, sign * self._s
        return x * c - y * s, x * s + y * c

    def to_episode(self, robot: np.ndarray, humans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World-frame robot (9,) and humans (N, 5) in the episode frame (positions, velocities, goal, heading)."""
        if self.identity:
            return robot, humans
        ox, oy = self.origin
        r = robot.copy()
        r[0], r[1] = self._rotate(robot[0] - ox, robot[1] - oy)
        r[2], r[3] = self._rotate(robot[2], robot[3])
        r[5], r[6] = self._rotate(robot[5] - ox, robot[6] - oy)
        r[8] = math.atan2(math.sin(robot[8] + self.angle), math.cos(robot[8] + self.angle))
        h = humans.copy()
        h[:, 0], h[:, 1] = self._rotate(humans[:, 0] - ox, humans[:, 1] - oy)
        h[:, 2], h[:, 3] = self._rotate(humans[:, 2], humans[:, 3])
        return r, h

    def velocity_to_world(self, velocity: np.ndarray) -> np.ndarray:
        """An episode-frame velocity (2,) in the world frame, m/s."""
        if self.identity:
            return velocity
        return np.array(self._rotate(velocity[0], velocity[1], -1.0), dtype=np.float64)
