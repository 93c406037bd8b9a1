"""The ROS interface of sg_dqn_nav: default topic names, message types and named QoS profiles.

Names are relative (``odom``, not ``/odom``) so that a namespace or a ``-r odom:=...`` remap moves
them; in the root namespace they resolve to the names below. ``/clock`` is absolute, as ROS time
requires.

==========================  ===============================  ================  ======================
topic (resolved)            type                             publisher         QoS profile
==========================  ===============================  ================  ======================
/clock                      rosgraph_msgs/Clock              crowd_sim         CLOCK_QOS
/odom                       nav_msgs/Odometry                crowd_sim         STATE_QOS
/humans                     sensor_msgs/PointCloud2          crowd_sim         STATE_QOS
/goal_pose                  geometry_msgs/PoseStamped        crowd_sim         LATCHED_QOS
/crowd_sim/markers          visualization_msgs/MarkerArray   crowd_sim         MARKER_QOS
/crowd_sim/step             diagnostic_msgs/DiagnosticArray  crowd_sim         REPORT_QOS
/crowd_sim/episode          diagnostic_msgs/DiagnosticArray  crowd_sim         REPORT_QOS
/cmd_vel                    geometry_msgs/Twist              planner           CMD_QOS (transient local)
/planner/info               diagnostic_msgs/DiagnosticArray  planner           LATCHED_QOS
/planner/markers            visualization_msgs/MarkerArray   planner           MARKER_QOS
/people_detections          geometry_msgs/PoseArray          crowd_sim         STATE_QOS
                            (sensor frame; publish_detections)
==========================  ===============================  ================  ======================
"""
from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2
from visualization_msgs.msg import MarkerArray

CLOCK = "/clock"
ODOM = "odom"
HUMANS = "humans"
GOAL = "goal_pose"
CMD_VEL = "cmd_vel"
PEOPLE = "people_detections"
MARKERS = "crowd_sim/markers"
STEP = "crowd_sim/step"
EPISODE = "crowd_sim/episode"
PLANNER_INFO = "planner/info"
PLANNER_MARKERS = "planner/markers"

RECORD_DEPTH = 1000
"""History depth of every recorded topic's publisher (and of the recorder's subscriptions). A reliable writer
resends what a reader missed only while it still holds it: a recorder that falls behind (CPU load) by up to
this many messages per topic loses none of them. At depth 50 a recorder stalled through three lockstep
episodes (CI, 2026-12-24) kept only the last 50 states; a keep-last writer never blocks, so the depth costs
memory (~1 MB for the states), not the simulator's pace."""

STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""Robot and crowd state as published: reliable (the recorder must not drop a step), volatile (a late planner
must not answer old states)."""
PLANNER_STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)
"""The planner's subscription to the state: compatible with STATE_QOS, but a planner answers every state it
takes, so a deep queue would only make one that fell behind answer older states."""
CMD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Velocity commands as published: reliable, held as deep as the other recorded topics, and transient-local so
that a recorder which matches the planner late (discovery under load: in CI, 3 s after a 3-episode run had
ended) still receives every command. Volatile readers (the simulator, a robot base) match it and get no old
ones."""
SIM_CMD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
"""The simulator's subscription to the commands (the usual cmd_vel profile: reliable, volatile, depth 10):
a simulator started after the planner must not take the planner's old commands for answers."""
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""The latest value for late joiners (like nav2's map / amcl_pose profiles): goal, planner info."""
REPORT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Step and episode reports, which the metrics are computed from: a recorder that joins late still
receives the last 1000."""
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
"""Reliable publisher (rclpy's time source subscribes best-effort, depth 1; the recorder reliably)."""
MARKER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
"""RViz display."""


@dataclass(frozen=True)
class TopicSpec:
    """A topic of the interface: its default name, message class and the publisher's QoS."""

    name: str
    msg_type: type
    qos: QoSProfile

    @property
    def type_name(self) -> str:
        """e.g. ``'nav_msgs/msg/Odometry'`` (the rosbag2 / rosbags spelling)."""
        module = self.msg_type.__module__.split(".")[0]
        return f"{module}/msg/{self.msg_type.__name__}"


TOPICS = {s.name: s for s in (
    TopicSpec(CLOCK, Clock, CLOCK_QOS),
    TopicSpec(ODOM, Odometry, STATE_QOS),
    TopicSpec(HUMANS, PointCloud2, STATE_QOS),
    TopicSpec(GOAL, PoseStamped, LATCHED_QOS),
    TopicSpec(MARKERS, MarkerArray, MARKER_QOS),
    TopicSpec(STEP, DiagnosticArray, REPORT_QOS),
    TopicSpec(EPISODE, DiagnosticArray, REPORT_QOS),
    TopicSpec(CMD_VEL, Twist, CMD_QOS),
    TopicSpec(PLANNER_INFO, DiagnosticArray, LATCHED_QOS),
    TopicSpec(PLANNER_MARKERS, MarkerArray, MARKER_QOS),
    TopicSpec(PEOPLE, PoseArray, STATE_QOS),
)}
"""Every topic, by default (relative) name."""

def cmd_vel_spec(stamped: bool) -> TopicSpec:
    """``/cmd_vel`` as Twist, or as TwistStamped where the nodes run with ``enable_stamped_cmd_vel``."""
    return TopicSpec(CMD_VEL, TwistStamped, CMD_QOS) if stamped else TOPICS[CMD_VEL]


RECORDED_TOPICS = (CLOCK, ODOM, HUMANS, GOAL, MARKERS, STEP, EPISODE, CMD_VEL, PLANNER_INFO)
"""What the recorder writes by default (everything but the planner's attention display)."""


def spec_for(resolved_name: str) -> TopicSpec:
    """The spec of a resolved name such as ``/odom`` or ``/ns/odom`` (matched on the default suffix)."""
    if resolved_name in TOPICS:
        return TOPICS[resolved_name]
    for name, spec in TOPICS.items():
        if resolved_name == "/" + name or resolved_name.endswith("/" + name):
            return spec
    raise ValueError(f"unknown topic {resolved_name!r}: this tool handles {sorted(TOPICS)}")
