"""Building and writing ROS messages (sensor_msgs/PointCloud2, sensor_msgs/Imu) with rosbags.

ROS time stamps are UTC Unix time; GNSS times here are GPS time. ``gps_to_unix_ns`` and
``unix_ns_to_gps`` convert with the leap-second count (18 s since 2017).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .pointcloud2 import from_columns

GPS_UNIX_OFFSET_S = 315_964_800  # 1980-01-06 in Unix time
LEAP_SECONDS = 18  # GPS - UTC since 2017-01-01 (what the simulator writes)

# (UTC Unix time from which it holds, GPS - UTC in seconds): IERS Bulletin C
_LEAPS = np.array([(362793600, 1), (394329600, 2), (425865600, 3), (489024000, 4), (567993600, 5),
                   (631152000, 6), (662688000, 7), (709948800, 8), (741484800, 9), (773020800, 10),
                   (820454400, 11), (867715200, 12), (915148800, 13), (1136073600, 14), (1230768000, 15),
                   (1341100800, 16), (1435708800, 17), (1483228800, 18)])


def gps_minus_utc_s(unix_s):
    """GPS - UTC (leap seconds) at UTC Unix time(s): 13 s in 2005, 18 s since 2017 (an int for
    a scalar, an int array for an array)."""
    i = np.searchsorted(_LEAPS[:, 0], np.asarray(unix_s, float), side="right") - 1
    leap = np.where(i >= 0, _LEAPS[np.maximum(i, 0), 1], 0)
    return int(leap) if np.ndim(leap) == 0 else leap


def gps_to_unix_ns(gps_s: float, leap_s: int | None = None) -> int:
    """UTC Unix nanoseconds of a continuous GPS time (a scalar; leap seconds from the table
    unless given)."""
    if leap_s is None:
        leap_s = gps_minus_utc_s(gps_s + GPS_UNIX_OFFSET_S - LEAP_SECONDS)
        leap_s = gps_minus_utc_s(gps_s + GPS_UNIX_OFFSET_S - leap_s)
    return int(round((gps_s + GPS_UNIX_OFFSET_S - leap_s) * 1e9))


def unix_ns_to_gps(ns: int, leap_s: int | None = None) -> float:
    """Continuous GPS seconds of a UTC Unix time in nanoseconds (ROS stamps)."""
    if leap_s is None:
        leap_s = gps_minus_utc_s(ns * 1e-9)
    return ns * 1e-9 - GPS_UNIX_OFFSET_S + leap_s


def typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


class BagWriter:
    """A ROS2 bag (sqlite3 storage, format version 9) with a LiDAR and an IMU topic."""

    def __init__(self, path: str | Path, lidar_topic: str = "/lidar/points",
                 imu_topic: str = "/imu/data") -> None:
        from rosbags.rosbag2 import Writer

        self.ts = typestore()
        t = self.ts.types
        self._pc2, self._pf = t["sensor_msgs/msg/PointCloud2"], t["sensor_msgs/msg/PointField"]
        self._imu, self._hdr = t["sensor_msgs/msg/Imu"], t["std_msgs/msg/Header"]
        self._time, self._q = t["builtin_interfaces/msg/Time"], t["geometry_msgs/msg/Quaternion"]
        self._v3 = t["geometry_msgs/msg/Vector3"]
        self.writer = Writer(Path(path), version=9)
        self.writer.open()
        self.c_lidar = self.writer.add_connection(lidar_topic, self._pc2.__msgtype__, typestore=self.ts)
        self.c_imu = self.writer.add_connection(imu_topic, self._imu.__msgtype__, typestore=self.ts)

    def _header(self, stamp_ns: int, frame_id: str):
        return self._hdr(stamp=self._time(sec=stamp_ns // 1_000_000_000,
                                          nanosec=stamp_ns % 1_000_000_000), frame_id=frame_id)

    def write_points(self, stamp_ns: int, frame_id: str, columns: dict[str, np.ndarray]) -> None:
        data, fields, step = from_columns(columns)
        n = len(next(iter(columns.values())))
        msg = self._pc2(header=self._header(stamp_ns, frame_id), height=1, width=n,
                        fields=[self._pf(name=nm, offset=off, datatype=dt, count=c)
                                for nm, off, dt, c in fields],
                        is_bigendian=False, point_step=step, row_step=step * n, data=data,
                        is_dense=True)
        self.writer.write(self.c_lidar, stamp_ns, self.ts.serialize_cdr(msg, self._pc2.__msgtype__))

    def write_imu(self, stamp_ns: int, frame_id: str, quat_xyzw: np.ndarray, gyro: np.ndarray,
                  acc: np.ndarray, cov_q: np.ndarray, cov_w: np.ndarray, cov_a: np.ndarray) -> None:
        msg = self._imu(header=self._header(stamp_ns, frame_id),
                        orientation=self._q(x=float(quat_xyzw[0]), y=float(quat_xyzw[1]),
                                            z=float(quat_xyzw[2]), w=float(quat_xyzw[3])),
                        orientation_covariance=cov_q,
                        angular_velocity=self._v3(x=float(gyro[0]), y=float(gyro[1]), z=float(gyro[2])),
                        angular_velocity_covariance=cov_w,
                        linear_acceleration=self._v3(x=float(acc[0]), y=float(acc[1]), z=float(acc[2])),
                        linear_acceleration_covariance=cov_a)
        self.writer.write(self.c_imu, stamp_ns, self.ts.serialize_cdr(msg, self._imu.__msgtype__))

    def close(self) -> None:
        self.writer.close()
