"""The crowd: humans (N, 5) <-> sensor_msgs/PointCloud2.

One point per human, ``height = 1``, ``width = N``, fields (little-endian, point_step 24 bytes):

========  ========  =======  ====================================
field     datatype  offset   meaning
========  ========  =======  ====================================
x         FLOAT32   0        position, m, world frame (``map``)
y         FLOAT32   4        position, m
vx        FLOAT32   8        velocity, m/s, world frame
vy        FLOAT32   12       velocity, m/s
radius    FLOAT32   16       m
id        UINT32    20       stable human id
========  ========  =======  ====================================

PointCloud2 is self-describing, so the reader looks fields up by name and accepts FLOAT64 fields,
other offsets and big-endian data as well. An empty crowd is a cloud of width 0.
"""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField

from .robot import WORLD_FRAMES, _check_frame
from .stamps import ns_to_time

HUMAN_FIELDS = ("x", "y", "vx", "vy", "radius")
"""The float fields, in the column order of a humans (N, 5) array."""

_DTYPES = {
    PointField.INT8: "i1", PointField.UINT8: "u1", PointField.INT16: "i2", PointField.UINT16: "u2",
    PointField.INT32: "i4", PointField.UINT32: "u4", PointField.FLOAT32: "f4", PointField.FLOAT64: "f8",
}
_POINT_DTYPE = np.dtype({"names": list(HUMAN_FIELDS) + ["id"], "formats": ["<f4"] * 5 + ["<u4"],
                         "offsets": [0, 4, 8, 12, 16, 20], "itemsize": 24})


def crowd_array(humans) -> np.ndarray:
    """Humans as a finite float64 (N, 5) array [px, py, vx, vy, radius]; ValueError otherwise (the checks of
    every crowd writer: this module's and msg_adapters.cdr's)."""
    h = np.asarray(humans, dtype=np.float64)
    if h.size == 0:
        h = h.reshape(0, 5)
    if h.ndim != 2 or h.shape[1] != 5:
        raise ValueError(f"humans must have shape (N, 5) [px, py, vx, vy, radius], got {h.shape}")
    if not np.isfinite(h).all():
        raise ValueError("human states contain NaN or inf")
    return h


def humans_to_pointcloud(humans, stamp_ns: int, frame_id: str = "map", ids=None) -> PointCloud2:
    """Humans (N, 5) [px, py, vx, vy, radius] -> PointCloud2 (float32 fields, uint32 ids).

    :param ids: (N,) non-negative integer ids; default 0..N-1 (the simulator's human index).
    """
    h = crowd_array(humans)
    n = h.shape[0]
    ids = np.arange(n) if ids is None else np.asarray(ids)
    if ids.shape != (n,) or (n and (ids.min() < 0 or ids.max() >= 2**32)):
        raise ValueError(f"ids must be {n} integers in [0, 2**32), got shape {ids.shape}")
    points = np.zeros(n, dtype=_POINT_DTYPE)
    for i, name in enumerate(HUMAN_FIELDS):
        points[name] = h[:, i]
    points["id"] = ids
    msg = PointCloud2()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.height, msg.width = 1, n
    msg.fields = [PointField(name=name, offset=off, datatype=PointField.FLOAT32, count=1)
                  for name, off in zip(HUMAN_FIELDS, (0, 4, 8, 12, 16))]
    msg.fields.append(PointField(name="id", offset=20, datatype=PointField.UINT32, count=1))
    msg.is_bigendian = False
    msg.point_step = _POINT_DTYPE.itemsize
    msg.row_step = msg.point_step * n
    msg.data = points.tobytes()
    msg.is_dense = True
    return msg


def pointcloud_to_humans(msg, world_frames: tuple[str, ...] = WORLD_FRAMES) -> tuple[np.ndarray, np.ndarray]:
    """PointCloud2 -> (humans (N, 5) float64 [px, py, vx, vy, radius], ids (N,) int64).

    Without an ``id`` field the ids are 0..N-1.
    """
    _check_frame(msg.header.frame_id, "humans point cloud", world_frames)
    fields = {f.name: f for f in msg.fields}
    missing = [name for name in HUMAN_FIELDS if name not in fields]
    if missing:
        raise ValueError(f"humans PointCloud2 lacks field(s) {missing} (has {sorted(fields)}); "
                         f"publish float32 fields {list(HUMAN_FIELDS)} and uint32 'id'")
    n = int(msg.height) * int(msg.width)
    step = int(msg.point_step)
    data = np.frombuffer(bytes(msg.data) if isinstance(msg.data, list) else msg.data, dtype=np.uint8)
    if data.size < n * step or (n and int(msg.row_step) * int(msg.height) != data.size):
        raise ValueError(f"humans PointCloud2 holds {data.size} bytes of data, expected "
                         f"{n} points x {step} bytes (row_step {msg.row_step}, height {msg.height})")
    order = ">" if msg.is_bigendian else "<"
    used = list(HUMAN_FIELDS) + (["id"] if "id" in fields else [])
    formats = []
    for name in used:
        f = fields[name]
        if f.datatype not in _DTYPES or int(f.count) != 1:
            raise ValueError(f"humans PointCloud2 field {name!r} has datatype {f.datatype} x {f.count}; "
                             "expected one FLOAT32 or FLOAT64 (UINT32 for 'id')")
        formats.append(order + _DTYPES[f.datatype])
        end = int(f.offset) + np.dtype(_DTYPES[f.datatype]).itemsize
        if int(f.offset) < 0 or end > step:
            raise ValueError(f"humans PointCloud2 field {name!r} (offset {f.offset}, ending at byte {end}) does not "
                             f"fit in point_step {step}")
    dtype = np.dtype({"names": used, "formats": formats, "offsets": [int(fields[n_].offset) for n_ in used],
                      "itemsize": step})
    points = np.frombuffer(data[: n * step].tobytes(), dtype=dtype, count=n)
    humans = np.stack([points[name].astype(np.float64) for name in HUMAN_FIELDS], axis=-1).reshape(n, 5)
    if not np.isfinite(humans).all():
        raise ValueError("humans PointCloud2 contains NaN or inf")
    ids = points["id"].astype(np.int64) if "id" in fields else np.arange(n, dtype=np.int64)
    return humans, ids
