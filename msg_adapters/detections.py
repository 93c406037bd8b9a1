"""People detections: positions (M, 2) <-> geometry_msgs/PoseArray, and the sensor-frame contract.

A detector publishes the people it sees as a PoseArray in its own frame (no ids, no velocities; orientation unused).
Without tf2, the sensor's mount on the robot is a fixed offset (x, y, yaw) in the robot's body frame, and the
robot's pose comes from the odometry of the same stamp: a point p in the sensor frame is, in the world (odometry)
frame, ``robot_xy + R(robot_yaw) (mount_xy + R(mount_yaw) p)``.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Pose, PoseArray

from crowd_sim_node.kinematics import rotate_xy

from .stamps import ns_to_time


def sensor_to_world(points, robot_xy, robot_yaw: float, mount=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(M, 2) positions in the sensor frame -> the world frame, m."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    in_body = np.asarray(mount[:2], dtype=np.float64) + rotate_xy(p, mount[2])
    return np.asarray(robot_xy, dtype=np.float64) + rotate_xy(in_body, robot_yaw)


def world_to_sensor(points, robot_xy, robot_yaw: float, mount=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The inverse of :func:`sensor_to_world`."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    in_body = rotate_xy(p - np.asarray(robot_xy, dtype=np.float64), -robot_yaw)
    return rotate_xy(in_body - np.asarray(mount[:2], dtype=np.float64), -mount[2])


def detections_to_pose_array(points, stamp_ns: int, frame_id: str) -> PoseArray:
    """(M, 2) positions (m, in ``frame_id``) -> PoseArray (identity orientations)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(p).all():
        raise ValueError("detections contain NaN or inf")
    msg = PoseArray()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    for x, y in p.tolist():
        pose = Pose()
        pose.position.x, pose.position.y = x, y
        pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


def pose_array_to_points(msg) -> np.ndarray:
    """PoseArray (or rosbags' dataclass) -> (M, 2) positions in its frame, m; ValueError for non-finite ones."""
    p = np.array([[pose.position.x, pose.position.y] for pose in msg.poses], dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(p).all():
        raise ValueError(f"PoseArray in {msg.header.frame_id!r} holds NaN or inf positions")
    return p
