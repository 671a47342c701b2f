"""Reading LiDAR and IMU messages from ROS1 and ROS2 bags through ``rosbags.highlevel.AnyReader``.

PointCloud2 messages of any field layout become structured numpy arrays; per-point times are
found under the usual names (``time``, ``t``, ``timestamp``, ``offset_time``) and returned in
seconds after the message stamp.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import InputFileError
from .pointcloud2 import to_structured
from .ros_messages import typestore

_TIME_FIELDS = (("time", 1.0), ("t", 1e-9), ("timestamp", 1.0), ("offset_time", 1e-9))


@dataclass
class PointCloudFrame:
    """One LiDAR frame.

    Attributes
    ----------
    stamp_ns : message header stamp (UTC Unix nanoseconds)
    points : (n, 3) float64 x, y, z in the sensor frame
    time_s : (n,) seconds after the stamp (None when the cloud has no per-point time)
    fields : the full structured array (intensity, ring, ...)
    """

    stamp_ns: int
    points: np.ndarray
    time_s: np.ndarray | None
    fields: np.ndarray


def _open(path: Path):
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise InputFileError(path, "bag not found")
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # rosbags raises several types for corrupt bags
        raise InputFileError(path, f"cannot open as a ROS1/ROS2 bag ({exc})") from None
    return reader


def _connections(reader, p: Path, topic: str) -> list:
    """The bag's connections on ``topic``; a clear error listing its topics when there are none."""
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        topics = sorted({c.topic for c in reader.connections})
        raise InputFileError(p, f"no topic {topic!r} in the bag (it has: {', '.join(topics)})")
    return conns


def iter_pointclouds(path: str | Path, topic: str = "/lidar/points") -> Iterator[PointCloudFrame]:
    """Yield the frames of a PointCloud2 topic in time order."""
    p = Path(path)
    reader = _open(p)
    try:
        conns = _connections(reader, p, topic)
        for n, (conn, _stamp, raw) in enumerate(reader.messages(connections=conns)):
            msg = reader.deserialize(raw, conn.msgtype)
            fields = [(f.name, f.offset, f.datatype, f.count) for f in msg.fields]
            names = {f[0] for f in fields}
            if not {"x", "y", "z"} <= names:
                raise InputFileError(p, f"PointCloud2 on {topic} has no x/y/z fields (fields: "
                                        f"{', '.join(sorted(names)) or 'none'})")
            try:
                arr = to_structured(msg.data, fields, msg.point_step, msg.width * msg.height,
                                    msg.is_bigendian)
            except ValueError as exc:  # unknown datatype, data shorter than width x height points
                raise InputFileError(p, f"PointCloud2 message {n} on {topic}: {exc}") from None
            xyz = np.column_stack([arr["x"], arr["y"], arr["z"]]).astype(np.float64)
            t = None
            for name, scale in _TIME_FIELDS:
                if name in names:
                    t = arr[name].astype(np.float64) * scale
                    break
            st = msg.header.stamp
            yield PointCloudFrame(int(st.sec) * 1_000_000_000 + int(st.nanosec), xyz, t, arr)
    finally:
        reader.close()


@dataclass
class ImuSeries:
    """IMU messages: stamps (UTC Unix ns), orientation quaternions (x, y, z, w; NaN rows when the
    message has none), angular rates (rad/s) and specific forces (m/s^2) in the IMU frame;
    ``orientation_var_rad2`` (n, 3): the diagonal of each message's orientation covariance (about
    x, y, z: roll, pitch, yaw variances), None when not read (a yaw variance of
    ``sensors.imu.UNKNOWN_YAW_VAR_RAD2`` or more says the AHRS gives no heading)."""

    stamp_ns: np.ndarray
    quat_xyzw: np.ndarray
    gyro_rad_s: np.ndarray
    acc_m_s2: np.ndarray
    orientation_var_rad2: np.ndarray | None = None


def read_imu(path: str | Path, topic: str = "/imu/data") -> ImuSeries:
    p = Path(path)
    reader = _open(p)
    try:
        conns = _connections(reader, p, topic)
        st, q, w, a, v = [], [], [], [], []
        for conn, _stamp, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            st.append(int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec))
            qq = [m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w]
            # sensor_msgs/Imu: covariance[0] = -1 means "no orientation estimate".
            has_q = m.orientation_covariance[0] >= 0
            q.append(qq if has_q else [np.nan] * 4)
            cq = m.orientation_covariance
            v.append([cq[0], cq[4], cq[8]] if has_q else [np.nan] * 3)
            w.append([m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z])
            a.append([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z])
    finally:
        reader.close()
    return ImuSeries(np.array(st, np.int64), np.array(q, float).reshape(-1, 4),
                     np.array(w, float).reshape(-1, 3), np.array(a, float).reshape(-1, 3),
                     np.array(v, float).reshape(-1, 3))
