"""Conversions between the project's numpy arrays and common_interfaces ROS 2 messages.

Pure functions, no node and no ROS graph: every ``*_to_*`` builder returns an rclpy message, and
every reader is duck-typed, so it accepts both an rclpy message and the dataclass that rosbags
deserializes from a bag (offline tools use the same code as the live nodes).

=====================  ==================================  =========================================
data                   message                             module
=====================  ==================================  =========================================
robot state (9,)       nav_msgs/Odometry (+ goal as        :mod:`msg_adapters.robot`
                       geometry_msgs/PoseStamped)
humans (N, 5)          sensor_msgs/PointCloud2             :mod:`msg_adapters.humans`
velocity command       geometry_msgs/Twist (body frame)    :mod:`msg_adapters.robot`
RViz display           visualization_msgs/MarkerArray      :mod:`msg_adapters.markers`
step / episode report  diagnostic_msgs/DiagnosticArray     :mod:`msg_adapters.reports`
stamps                 builtin_interfaces/Time, raw CDR    :mod:`msg_adapters.stamps`
simulator state        Clock, Odometry, PointCloud2 as     :mod:`msg_adapters.cdr`
                       CDR bytes (what the sim publishes)
topic names, QoS       (the interface table)               :mod:`msg_adapters.topics`
=====================  ==================================  =========================================

Frames (REP 103/105): world frame ``map``; ``odom`` is identical to ``map`` here (the simulator's
odometry is perfect); the robot is ``base_link``. Bad input raises a ValueError that says what is
wrong and what to send instead.
"""
from .humans import HUMAN_FIELDS, humans_to_pointcloud, pointcloud_to_humans
from .markers import crowd_markers
from .reports import (EpisodeReport, StepReport, diagnostic_values, from_diagnostic_array,
                      status_to_diagnostic_array, to_diagnostic_array)
from .robot import (goal_to_pose_stamped, odometry_to_robot, pose_stamped_to_goal, quaternion_to_yaw,
                    robot_to_odometry, twist_to_velocity, velocity_to_twist, yaw_to_quaternion)
from .stamps import has_stamp, ns_to_time, stamp_from_cdr, time_to_ns

__all__ = [
    "EpisodeReport", "HUMAN_FIELDS", "StepReport", "crowd_markers", "diagnostic_values", "from_diagnostic_array",
    "goal_to_pose_stamped", "has_stamp", "humans_to_pointcloud", "ns_to_time", "odometry_to_robot",
    "pointcloud_to_humans", "pose_stamped_to_goal", "quaternion_to_yaw", "robot_to_odometry",
    "stamp_from_cdr", "status_to_diagnostic_array", "time_to_ns", "to_diagnostic_array", "twist_to_velocity",
    "velocity_to_twist",
    "yaw_to_quaternion",
]
