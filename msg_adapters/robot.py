"""The robot: state (9,) <-> nav_msgs/Odometry, goal <-> geometry_msgs/PoseStamped, command <-> Twist.

Robot state (world frame, as :mod:`crowd_sim_node.env` and the policies use it):
``[px, py, vx, vy, radius, gx, gy, v_pref, theta]`` in m, m/s and rad.

Odometry follows REP 105: the pose is in ``header.frame_id`` (``odom``, identical to ``map`` here)
and the twist is in ``child_frame_id`` (``base_link``), i.e. the robot's **body** frame. So is
``cmd_vel``. The body frame is the world frame rotated by the robot's yaw, read from the
odometry orientation; the simulated holonomic robot keeps theta = pi/2, so yaw = theta. Radius,
goal and v_pref are not in Odometry: the goal comes from ``/goal_pose``, the other two from
parameters.
"""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry

from crowd_sim_node.kinematics import rotate_xy, wrap_angle

from .stamps import ns_to_time

WORLD_FRAMES = ("map", "odom")
"""Frames the nodes accept as world frame without tf (``odom`` coincides with ``map`` here)."""


def _finite(values: Iterable[float], what: str) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what} contains NaN or inf")


def _check_frame(frame_id: str, what: str, world_frames: tuple[str, ...]) -> None:
    if frame_id not in world_frames:
        raise ValueError(f"{what} is in frame {frame_id!r}, expected one of {world_frames}: "
                         "these nodes use no tf, so publish it in the world frame")


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Rotation about z by ``yaw`` rad as a quaternion (x, y, z, w)."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def quaternion_to_yaw(q) -> float:
    """Yaw (rad, in (-pi, pi]) of a geometry_msgs/Quaternion; ValueError if it is not a unit quaternion."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    _finite((x, y, z, w), "orientation quaternion")
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"orientation is not a unit quaternion (norm {norm:.4g}); an all-zero "
                         "orientation usually means the field was never set")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _rotate(vx: float, vy: float, angle: float) -> tuple[float, float]:
    x, y = rotate_xy((vx, vy), angle)
    return float(x), float(y)


def velocity_to_twist(velocity, yaw: float, turn_period: float | None = None) -> Twist:
    """World-frame velocity (vx, vy) in m/s -> Twist in the body frame of a robot with heading ``yaw``.

    Holonomic robot (``turn_period`` None): ``linear.x``, ``linear.y`` = the velocity in the body frame. Unicycle
    robot (``turn_period`` = its control step, s): ``linear.x`` = the speed, ``angular.z`` = the turn to the
    velocity's direction over one step, rad/s (a stop: zero), as a differential-drive base takes it.
    """
    v = np.asarray(velocity, dtype=np.float64)
    if v.shape != (2,):
        raise ValueError(f"velocity must have shape (2,) (vx, vy in m/s, world frame), got {v.shape}")
    _finite(v.tolist() + [yaw], "velocity command")
    twist = Twist()
    if turn_period is None:
        twist.linear.x, twist.linear.y = _rotate(float(v[0]), float(v[1]), -yaw)
        return twist
    speed = math.hypot(float(v[0]), float(v[1]))
    if speed > 0.0:
        twist.linear.x = speed
        twist.angular.z = wrap_angle(math.atan2(float(v[1]), float(v[0])) - yaw) / turn_period
    return twist


def twist_to_velocity(twist, yaw: float, turn_period: float | None = None) -> np.ndarray:
    """Body-frame Twist -> world-frame velocity (2,) in m/s for a robot with heading ``yaw``.

    Holonomic robot (``turn_period`` None): ``linear.x`` and ``linear.y``; the robot keeps its heading, so
    ``angular.z`` (and z components) are ignored. Unicycle robot: ``linear.x`` (>= 0: the simulated base drives
    forward) along the heading turned by ``angular.z`` over one step of ``turn_period`` s; ``linear.y`` is ignored.
    """
    bx, by, wz = float(twist.linear.x), float(twist.linear.y), float(twist.angular.z)
    _finite((bx, by, wz, yaw), "Twist")
    if turn_period is None:
        return np.array(_rotate(bx, by, yaw), dtype=np.float64)
    if bx < 0.0:
        raise ValueError(f"linear.x {bx} < 0: the simulated unicycle robot drives forward only")
    heading = yaw + wz * turn_period
    return np.array([bx * math.cos(heading), bx * math.sin(heading)], dtype=np.float64)


def odometry_values(robot) -> tuple[tuple[float, float], tuple[float, float, float, float], tuple[float, float]]:
    """Robot state (9,) -> what its Odometry holds: position (x, y), orientation quaternion (x, y, z, w) and the
    body-frame linear velocity (x, y); ValueError for a bad state (every odometry writer: this module's and
    msg_adapters.cdr's)."""
    r = np.asarray(robot, dtype=np.float64)
    if r.shape != (9,):
        raise ValueError(f"robot state must have shape (9,) [px, py, vx, vy, radius, gx, gy, v_pref, theta], "
                         f"got {r.shape}")
    values = r.tolist()
    _finite(values, "robot state")
    return (values[0], values[1]), yaw_to_quaternion(values[8]), _rotate(values[2], values[3], -values[8])


def robot_to_odometry(robot, stamp_ns: int, frame_id: str = "odom",
                      child_frame_id: str = "base_link") -> Odometry:
    """Robot state (9,) -> Odometry (pose in ``frame_id``, twist in the body frame ``child_frame_id``)."""
    (px, py), quaternion, (vx, vy) = odometry_values(robot)
    msg = Odometry()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = px, py
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = vx, vy
    return msg


def odometry_to_robot(odom, goal, radius: float, v_pref: float,
                      world_frames: tuple[str, ...] = WORLD_FRAMES) -> np.ndarray:
    """Odometry + goal (gx, gy) + radius + v_pref -> robot state (9,) in the world frame.

    The twist is rotated from the body frame to the world frame with the odometry's yaw.
    """
    _check_frame(odom.header.frame_id, "odometry", world_frames)
    g = np.asarray(goal, dtype=np.float64)
    if g.shape != (2,):
        raise ValueError(f"goal must have shape (2,) (gx, gy in m), got {g.shape}")
    yaw = quaternion_to_yaw(odom.pose.pose.orientation)
    px, py = float(odom.pose.pose.position.x), float(odom.pose.pose.position.y)
    vx, vy = _rotate(float(odom.twist.twist.linear.x), float(odom.twist.twist.linear.y), yaw)
    robot = np.array([px, py, vx, vy, radius, g[0], g[1], v_pref, yaw], dtype=np.float64)
    _finite(robot.tolist(), "robot state from odometry")
    if radius <= 0 or v_pref <= 0:
        raise ValueError(f"robot radius and v_pref must be positive, got {radius} m and {v_pref} m/s")
    return robot


def goal_to_pose_stamped(goal, stamp_ns: int, frame_id: str = "map") -> PoseStamped:
    """Goal (gx, gy) in m -> PoseStamped (identity orientation) in ``frame_id``."""
    g = np.asarray(goal, dtype=np.float64)
    if g.shape != (2,):
        raise ValueError(f"goal must have shape (2,) (gx, gy in m), got {g.shape}")
    _finite(g.tolist(), "goal")
    msg = PoseStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(g[0]), float(g[1])
    msg.pose.orientation.w = 1.0
    return msg


def pose_stamped_to_goal(msg, world_frames: tuple[str, ...] = WORLD_FRAMES) -> np.ndarray:
    """PoseStamped -> goal (2,) in m; its orientation is ignored (the task is to reach a point)."""
    _check_frame(msg.header.frame_id, "goal pose", world_frames)
    g = np.array([float(msg.pose.position.x), float(msg.pose.position.y)])
    _finite(g.tolist(), "goal pose")
    return g
