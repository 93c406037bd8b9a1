"""The state messages as CDR bytes: the simulator writes them (``Publisher.publish`` takes bytes), the
planner reads them from raw subscriptions.

Why: in lockstep the simulator publishes a Clock, an Odometry and a PointCloud2 per step; building them as
rclpy messages and letting rclpy convert and serialize them costs ~110 us a step in Python (docs/results.md),
about a sixth of the simulator's share of the critical path. These writers produce what
``rclpy.serialization.serialize_message`` makes of the messages that :func:`~msg_adapters.robot_to_odometry`,
:func:`~msg_adapters.humans_to_pointcloud` and ``Clock(clock=ns_to_time(t))`` build, after the same checks:
the same length and the same message for every reader (test_msg_adapters.py decodes them with rclpy); only
the alignment padding differs (zero here, uninitialised in Fast DDS's).

The readers (:func:`odometry_from_cdr`, :func:`pointcloud_from_cdr`) turn any publisher's serialized
Odometry / PointCloud2 (either byte order) into objects with the message's fields, which the adapters read
as they read rclpy messages; a message that does not parse is a ValueError that says where, never another
exception (test_msg_adapters.py cuts and corrupts messages at every byte). rclpy's deserialization of the
two messages cost ~40 us each in the planner; these take 4 and 11.

Layout: XCDR1 little endian as Fast DDS writes it (encapsulation header ``00 01 00 00``; primitives aligned to
their size, counted from the byte after the header; strings as uint32 length with the terminating NUL).
"""
from __future__ import annotations

import functools
import struct
from types import SimpleNamespace

from .humans import _POINT_DTYPE, crowd_array
from .reports import EpisodeReport, StepReport, report_status
from .robot import odometry_values
from .stamps import cdr_byte_order, split_ns

_HEADER = b"\x00\x01\x00\x00"
_FLOAT32, _UINT32 = 7, 6  # sensor_msgs/PointField datatypes


def _time(ns: int) -> bytes:
    return struct.pack("<iI", *split_ns(ns))


def _string(text: str, offset: int) -> tuple[bytes, int]:
    """A CDR string at ``offset`` (bytes after the encapsulation header): padding to 4, length, text, NUL."""
    data = text.encode() + b"\x00"
    pad = -offset % 4
    out = b"\x00" * pad + struct.pack("<I", len(data)) + data
    return out, offset + len(out)


def clock_cdr(stamp_ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``stamp_ns``."""
    return _HEADER + _time(stamp_ns)


def _stamped_header(stamp_ns: int, frame_id: str) -> tuple[bytes, int]:
    frame, offset = _string(frame_id, 8)
    return _time(stamp_ns) + frame, offset


_ZERO_COVARIANCE = bytes(36 * 8)


def odometry_cdr(robot, stamp_ns: int, frame_id: str = "odom", child_frame_id: str = "base_link") -> bytes:
    """nav_msgs/Odometry of robot state (9,), as :func:`~msg_adapters.robot_to_odometry` builds it."""
    (px, py), quaternion, (vx, vy) = odometry_values(robot)
    header, offset = _stamped_header(stamp_ns, frame_id)
    child, offset = _string(child_frame_id, offset)
    pad = -offset % 8
    pose = struct.pack("<7d", px, py, 0.0, *quaternion)
    twist = struct.pack("<6d", vx, vy, 0.0, 0.0, 0.0, 0.0)
    return b"".join((_HEADER, header, child, b"\x00" * pad, pose, _ZERO_COVARIANCE, twist, _ZERO_COVARIANCE))


@functools.lru_cache(maxsize=8)
def _fields_cdr(offset: int) -> tuple[bytes, int]:
    """The fields sequence of _POINT_DTYPE (x, y, vx, vy, radius: FLOAT32; id: UINT32; count 1) at ``offset``."""
    out = [struct.pack("<I", len(_POINT_DTYPE.names))]
    offset += 4
    for name in _POINT_DTYPE.names:  # the layout humans_to_pointcloud writes
        text, offset = _string(name, offset)
        pad = -offset % 4  # offset (uint32) after the name
        out += [text, b"\x00" * pad, struct.pack("<I", _POINT_DTYPE.fields[name][1])]
        offset += pad + 4
        out.append(struct.pack("<B", _UINT32 if name == "id" else _FLOAT32))
        offset += 1
        pad = -offset % 4  # count (uint32)
        out += [b"\x00" * pad, struct.pack("<I", 1)]
        offset += pad + 4
    return b"".join(out), offset


def pointcloud_cdr(humans, stamp_ns: int, frame_id: str = "map") -> bytes:
    """sensor_msgs/PointCloud2 of humans (N, 5), as :func:`~msg_adapters.humans_to_pointcloud` builds it
    (ids 0..N-1)."""
    rows = crowd_array(humans).tolist()
    n = len(rows)
    try:  # float32 fields, uint32 id: one point of _POINT_DTYPE per human
        data = struct.pack("<" + "5fI" * n, *[v for i, row in enumerate(rows) for v in (*row, i)])
    except OverflowError:
        raise ValueError("a human state does not fit float32") from None
    header, offset = _stamped_header(stamp_ns, frame_id)
    pad = -offset % 4
    fields, offset = _fields_cdr(offset + pad + 8)  # after height, width
    # is_bigendian (bool), then point_step / row_step (uint32, aligned), data (uint32 length + bytes), is_dense
    pad2 = -(offset + 1) % 4
    return b"".join((_HEADER, header, b"\x00" * pad, struct.pack("<II", 1, n), fields, b"\x00" * (1 + pad2),
                     struct.pack("<III", _POINT_DTYPE.itemsize, len(data), len(data)), data, b"\x01"))


def report_cdr(report: StepReport | EpisodeReport, stamp_ns: int) -> bytes:
    """diagnostic_msgs/DiagnosticArray of a step or episode report, as :func:`~msg_adapters.to_diagnostic_array`
    builds it (header frame ''; one status: level byte, name, message, hardware_id, values)."""
    level, name, message, hardware_id, values = report_status(report)
    header, offset = _stamped_header(stamp_ns, "")
    pad = -offset % 4
    out = [_HEADER, header, b"\x00" * pad, struct.pack("<I", 1), level]
    offset += pad + 4 + 1
    for text in (name, message, hardware_id):
        data, offset = _string(text, offset)
        out.append(data)
    pad = -offset % 4
    out += [b"\x00" * pad, struct.pack("<I", len(values))]
    offset += pad + 4
    for key, value in values:
        for text in (key, value):
            data, offset = _string(text, offset)
            out.append(data)
    return b"".join(out)


# ----------------------------------------------------------------------------------------------- readers
class _Reader:
    """Bounds-checked reads of a CDR buffer (offsets count from the byte after the encapsulation header)."""

    def __init__(self, raw, what: str) -> None:
        self.raw, self.what = memoryview(raw), what
        self.endian = cdr_byte_order(self.raw, what)
        self.offset = 0

    def read(self, fmt: str, align: int) -> tuple:
        self.offset += -self.offset % align
        size = struct.calcsize("<" + fmt)
        start = 4 + self.offset
        if start + size > len(self.raw):
            raise ValueError(f"{self.what}: message cut short ({len(self.raw)} bytes, a field needs byte "
                             f"{start + size})")
        self.offset += size
        return struct.unpack_from(self.endian + fmt, self.raw, start)

    def string(self) -> str:
        (n,) = self.read("I", 4)
        start = 4 + self.offset
        if n == 0 or start + n > len(self.raw) or self.raw[start + n - 1] != 0:
            raise ValueError(f"{self.what}: a string of {n} bytes at byte {start} does not fit the message")
        self.offset += n
        try:
            return bytes(self.raw[start:start + n - 1]).decode()
        except UnicodeDecodeError:
            raise ValueError(f"{self.what}: a string at byte {start} is not UTF-8") from None

    def octets(self) -> bytes:
        (n,) = self.read("I", 4)
        start = 4 + self.offset
        if start + n > len(self.raw):
            raise ValueError(f"{self.what}: {n} data bytes at byte {start} do not fit the message")
        self.offset += n
        return bytes(self.raw[start:start + n])


def _header(r: _Reader) -> SimpleNamespace:
    sec, nanosec = r.read("iI", 4)
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id=r.string())


def _xyz(values) -> SimpleNamespace:
    return SimpleNamespace(x=values[0], y=values[1], z=values[2])


def odometry_from_cdr(raw) -> SimpleNamespace:
    """A serialized nav_msgs/Odometry -> an object with its fields (header, child_frame_id, pose, twist; the
    covariances are skipped), for :func:`~msg_adapters.odometry_to_robot`. ValueError if it is not one."""
    r = _Reader(raw, "nav_msgs/Odometry")
    header, child = _header(r), r.string()
    pose = r.read("7d", 8)
    r.read("36d", 8)
    twist = r.read("6d", 8)
    r.read("36d", 8)
    return SimpleNamespace(
        header=header, child_frame_id=child,
        pose=SimpleNamespace(pose=SimpleNamespace(position=_xyz(pose[:3]), orientation=SimpleNamespace(
            x=pose[3], y=pose[4], z=pose[5], w=pose[6]))),
        twist=SimpleNamespace(twist=SimpleNamespace(linear=_xyz(twist[:3]), angular=_xyz(twist[3:]))))


def pointcloud_from_cdr(raw) -> SimpleNamespace:
    """A serialized sensor_msgs/PointCloud2 -> an object with its fields, for
    :func:`~msg_adapters.pointcloud_to_humans`. ValueError if it is not one."""
    r = _Reader(raw, "sensor_msgs/PointCloud2")
    header = _header(r)
    height, width, n_fields = r.read("III", 4)
    if n_fields * 13 > len(r.raw):  # each field takes at least 13 bytes
        raise ValueError(f"sensor_msgs/PointCloud2: {n_fields} fields do not fit a message of {len(r.raw)} bytes")
    fields = []
    for _ in range(n_fields):
        name = r.string()
        (offset,) = r.read("I", 4)
        (datatype,) = r.read("B", 1)
        (count,) = r.read("I", 4)
        fields.append(SimpleNamespace(name=name, offset=offset, datatype=datatype, count=count))
    (is_bigendian,) = r.read("B", 1)
    point_step, row_step = r.read("II", 4)
    data = r.octets()
    (is_dense,) = r.read("B", 1)
    return SimpleNamespace(header=header, height=height, width=width, fields=fields, is_bigendian=bool(is_bigendian),
                           point_step=point_step, row_step=row_step, data=data, is_dense=bool(is_dense))
