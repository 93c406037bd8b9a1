"""Times: integer nanoseconds <-> builtin_interfaces/Time, and the stamp of a serialized message.

The recorder receives messages as raw CDR bytes (``raw=True`` subscriptions) and files each one by
its header stamp without deserializing it; :func:`stamp_from_cdr` reads that stamp.
"""
from __future__ import annotations

import struct

from builtin_interfaces.msg import Time

NS_PER_S = 1_000_000_000

STAMP_AT_START = frozenset({
    "nav_msgs/msg/Odometry",
    "sensor_msgs/msg/PointCloud2",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/PoseArray",
    "diagnostic_msgs/msg/DiagnosticArray",
    "rosgraph_msgs/msg/Clock",
    "std_msgs/msg/Header",
})
"""Message types whose first field is a ``builtin_interfaces/Time`` (a header's stamp, or Clock)."""


def split_ns(ns: int) -> tuple[int, int]:
    """Non-negative integer nanoseconds -> (sec, nanosec) of a builtin_interfaces/Time (int32 seconds)."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"a ROS time must be >= 0 ns, got {ns}")
    sec, nanosec = divmod(ns, NS_PER_S)
    if sec >= 2**31:
        raise ValueError(f"time {ns} ns does not fit builtin_interfaces/Time (int32 seconds)")
    return sec, nanosec


def ns_to_time(ns: int) -> Time:
    """Non-negative integer nanoseconds -> builtin_interfaces/Time."""
    sec, nanosec = split_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


def time_to_ns(stamp) -> int:
    """builtin_interfaces/Time (rclpy or rosbags) -> integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def cdr_byte_order(raw, what: str = "") -> str:
    """The struct byte order ('<' or '>') of a CDR-serialized message, from its 4-byte encapsulation header;
    ValueError (prefixed ``what: ``) if it has none."""
    if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
        prefix = f"{what}: " if what else ""
        raise ValueError(f"{prefix}not a CDR message (encapsulation header {bytes(raw[:4])!r})")
    return "<" if raw[1] == 1 else ">"


def has_stamp(msgtype: str) -> bool:
    """Whether :func:`stamp_from_cdr` can find a stamp in messages of ``msgtype`` (e.g. not in a Twist)."""
    return msgtype in STAMP_AT_START or msgtype == "visualization_msgs/msg/MarkerArray"


def stamp_from_cdr(raw: bytes, msgtype: str) -> int | None:
    """The leading stamp of a CDR-serialized message in ns, or None if its type has none.

    :param raw: the serialized message, starting with the 4-byte CDR encapsulation header.
    :param msgtype: e.g. ``'nav_msgs/msg/Odometry'``; only the types in :data:`STAMP_AT_START`
        (and visualization_msgs/MarkerArray, through its first marker) have a stamp.
    """
    endian = cdr_byte_order(raw)
    if msgtype in STAMP_AT_START:
        offset = 4
    elif msgtype == "visualization_msgs/msg/MarkerArray":
        if len(raw) < 8 or struct.unpack_from(endian + "I", raw, 4)[0] == 0:
            return None
        offset = 8
    else:
        return None
    if len(raw) < offset + 8:
        raise ValueError(f"{msgtype} message of {len(raw)} bytes is too short to hold a stamp")
    sec, nanosec = struct.unpack_from(endian + "iI", raw, offset)
    return sec * NS_PER_S + nanosec
