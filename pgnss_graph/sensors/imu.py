"""The IMU stream: samples in GPS seconds, rotated into the body frame, growing as they arrive.

One type serves every consumer: the graph's preintegration (``factors.imu``), the reference
UKF's prediction and orientation updates, and the perception's attitude (the AHRS orientation
when the IMU message carries one). A live navigator appends samples as their events arrive, so
whatever reads the stream at epoch t sees only samples stamped at or before t.

An AHRS without a magnetometer knows roll and pitch but not where north is; its message says so
with a huge yaw variance (sensor_msgs/Imu has no other way). Such a sample's yaw is never handed
out as a heading: :meth:`ImuStream.orientation_at` gives its roll and pitch with the caller's
own yaw, or nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

#: a published yaw variance (rad^2) at or above this says the AHRS gives no heading: (pi rad)^2
#: is an error that covers every direction (robot_localization's convention of a huge variance)
UNKNOWN_YAW_VAR_RAD2 = float(np.pi ** 2)


@dataclass
class ImuStream:
    """Time-ordered IMU samples.

    Attributes
    ----------
    t_s : (n,) GPS seconds
    acc_m_s2 : (n, 3) specific force, body frame
    gyro_rad_s : (n, 3) angular rate, body frame
    R_w_body : (n, 3, 3) AHRS orientation (its reference frame, ENU-like, <- body), NaN rows
        where a message had none; None when no sample had one
    yaw_known : (n,) bool, False where the message's yaw variance says the AHRS has no heading
        (its yaw then means nothing); None: every orientation has its heading
    orientation_var_rad2 : (n, 3) the roll, pitch, yaw variances each message states (NaN where
        it states none); None: not stated
    """

    t_s: np.ndarray
    acc_m_s2: np.ndarray
    gyro_rad_s: np.ndarray
    R_w_body: np.ndarray | None = None
    yaw_known: np.ndarray | None = None
    orientation_var_rad2: np.ndarray | None = None
    _chunks: list = field(default_factory=list, repr=False)

    @classmethod
    def empty(cls) -> "ImuStream":
        return cls(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), None)

    @classmethod
    def from_series(cls, imu, R_body_imu: np.ndarray | None = None) -> "ImuStream":
        """From an :class:`~pgnss_graph.datasets.rosbag_source.ImuSeries` (IMU frame, UTC ns)."""
        from ..datasets.ros_messages import unix_ns_to_gps

        R = np.eye(3) if R_body_imu is None else np.asarray(R_body_imu, float)
        t = np.asarray(unix_ns_to_gps(np.asarray(imu.stamp_ns, np.int64)), float).reshape(-1)
        ok = np.isfinite(imu.acc_m_s2).all(axis=1) & np.isfinite(imu.gyro_rad_s).all(axis=1)
        o = np.argsort(t[ok], kind="stable")
        q = np.asarray(imu.quat_xyzw, float)[ok][o]
        Rw, known, var_o = None, None, None
        qok = np.isfinite(q).all(axis=1) & (np.linalg.norm(np.where(np.isfinite(q), q, 0.0), axis=1) > 0.5)
        if qok.any():
            Rw = np.full((q.shape[0], 3, 3), np.nan)
            Rw[qok] = Rotation.from_quat(q[qok]).as_matrix() @ R.T
            var = getattr(imu, "orientation_var_rad2", None)
            if var is not None:
                var_o = np.asarray(var, float)[ok][o].reshape(-1, 3)
                yaw_var = var_o[:, 2]
                unknown = np.isfinite(yaw_var) & (yaw_var >= UNKNOWN_YAW_VAR_RAD2)
                known = ~unknown if unknown.any() else None
        return cls(t[ok][o], (imu.acc_m_s2[ok] @ R.T)[o], (imu.gyro_rad_s[ok] @ R.T)[o], Rw, known, var_o)

    def __len__(self) -> int:
        return int(self.t_s.size)

    def slice(self, t_from_s: float, t_to_s: float) -> "ImuStream":
        """Samples with t_from < t <= t_to (what an event carries between two others)."""
        a = int(np.searchsorted(self.t_s, t_from_s, "right"))
        b = int(np.searchsorted(self.t_s, t_to_s, "right"))
        return ImuStream(self.t_s[a:b], self.acc_m_s2[a:b], self.gyro_rad_s[a:b],
                         None if self.R_w_body is None else self.R_w_body[a:b],
                         None if self.yaw_known is None else self.yaw_known[a:b],
                         None if self.orientation_var_rad2 is None else self.orientation_var_rad2[a:b])

    def append(self, other: "ImuStream") -> None:
        """Add later samples (a live stream growing event by event); older ones are ignored."""
        if len(other) == 0:
            return
        keep = other.t_s > (self.t_s[-1] if len(self) else -np.inf)
        if not keep.any():
            return
        n_old = len(self)
        self.t_s = np.concatenate([self.t_s, other.t_s[keep]])
        self.acc_m_s2 = np.concatenate([self.acc_m_s2, other.acc_m_s2[keep]])
        self.gyro_rad_s = np.concatenate([self.gyro_rad_s, other.gyro_rad_s[keep]])
        if other.R_w_body is not None or self.R_w_body is not None:
            mine = self.R_w_body if self.R_w_body is not None else np.full((n_old, 3, 3), np.nan)
            theirs = (other.R_w_body[keep] if other.R_w_body is not None
                      else np.full((int(keep.sum()), 3, 3), np.nan))
            self.R_w_body = np.concatenate([mine, theirs])
        if other.yaw_known is not None or self.yaw_known is not None:
            mine = self.yaw_known if self.yaw_known is not None else np.ones(n_old, bool)
            theirs = other.yaw_known[keep] if other.yaw_known is not None else np.ones(int(keep.sum()), bool)
            self.yaw_known = np.concatenate([mine, theirs])
        if other.orientation_var_rad2 is not None or self.orientation_var_rad2 is not None:
            mine = (self.orientation_var_rad2 if self.orientation_var_rad2 is not None
                    else np.full((n_old, 3), np.nan))
            theirs = (other.orientation_var_rad2[keep] if other.orientation_var_rad2 is not None
                      else np.full((int(keep.sum()), 3), np.nan))
            self.orientation_var_rad2 = np.concatenate([mine, theirs])

    def drop_before(self, t_s: float) -> None:
        """Forget samples older than ``t_s`` (bounded memory in long live runs)."""
        a = int(np.searchsorted(self.t_s, t_s, "left"))
        if a > 0:
            self.t_s, self.acc_m_s2, self.gyro_rad_s = self.t_s[a:], self.acc_m_s2[a:], self.gyro_rad_s[a:]
            if self.R_w_body is not None:
                self.R_w_body = self.R_w_body[a:]
            if self.yaw_known is not None:
                self.yaw_known = self.yaw_known[a:]
            if self.orientation_var_rad2 is not None:
                self.orientation_var_rad2 = self.orientation_var_rad2[a:]

    def covers(self, t0_s: float, t1_s: float, max_gap_s: float) -> bool:
        """Samples span [t0, t1] (the last one held for at most ``max_gap_s``) with no gap longer
        than ``max_gap_s``."""
        if self.t_s.size < 2 or self.t_s[0] > t0_s or self.t_s[-1] < t1_s - max_gap_s:
            return False
        i0 = max(int(np.searchsorted(self.t_s, t0_s, "right")) - 1, 0)
        i1 = min(int(np.searchsorted(self.t_s, t1_s, "left")), self.t_s.size - 1)
        return bool(np.all(np.diff(self.t_s[i0:i1 + 1]) <= max_gap_s))

    def segments(self, t_a: float, t_b: float, max_hold_s: float = 0.2
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(dts, gyro, acc, stale) of the zero-order-hold segments covering (t_a, t_b]; a
        segment is ``stale`` when its sample is more than ``max_hold_s`` old (an IMU gap, or
        before the first sample): the caller predicts those without the IMU."""
        if len(self) == 0:
            return np.array([t_b - t_a]), np.zeros((1, 3)), np.zeros((1, 3)), np.array([True])
        inside = self.t_s[(self.t_s > t_a) & (self.t_s < t_b)]
        edges = np.concatenate([[t_a], inside, [t_b]])
        dts = np.diff(edges)
        j = np.searchsorted(self.t_s, edges[:-1], side="right") - 1
        stale = (j < 0) | (edges[1:] - self.t_s[np.clip(j, 0, None)] > max_hold_s)
        j = np.clip(j, 0, len(self.t_s) - 1)
        keep = dts > 0
        return dts[keep], self.gyro_rad_s[j[keep]], self.acc_m_s2[j[keep]], stale[keep]

    def orientation_at(self, t_s: float, max_gap_s: float = 0.05, causal: bool = True,
                       yaw_from: np.ndarray | None = None) -> np.ndarray | None:
        """(3, 3) AHRS orientation of the sample nearest ``t_s`` (``causal``: the latest at or
        before it), None beyond ``max_gap_s`` or without orientation.

        A sample without heading (``yaw_known`` False) gives None, unless ``yaw_from`` (3, 3), a
        rotation ENU <- body whose yaw the caller has (its own estimate), is given: then the
        AHRS's roll and pitch with that yaw (ZYX). A sample with heading is returned as it is.
        """
        got = self.orientation_sample(t_s, max_gap_s, causal)
        if got is None:
            return None
        R, known = got
        if known:
            return R
        return None if yaw_from is None else with_yaw_of(R, np.asarray(yaw_from, float))

    def _orientation_index(self, t_s: float, max_gap_s: float, causal: bool) -> int | None:
        """Index of the sample :meth:`orientation_at` uses (the nearest, or the latest at or
        before ``t_s`` when causal, within ``max_gap_s`` and with an orientation), else None."""
        if self.R_w_body is None or len(self) == 0:
            return None
        j = int(np.searchsorted(self.t_s, t_s, "right"))
        cands = [j - 1] if causal else [i for i in (j - 1, j) if i < len(self)]
        cands = [i for i in cands if i >= 0]
        if not cands:
            return None
        i = min(cands, key=lambda i: abs(self.t_s[i] - t_s))
        if abs(self.t_s[i] - t_s) > max_gap_s or not np.isfinite(self.R_w_body[i]).all():
            return None
        return i

    def orientation_sample(self, t_s: float, max_gap_s: float = 0.05, causal: bool = True
                           ) -> tuple[np.ndarray, bool] | None:
        """(R (3, 3), yaw_known) of the sample :meth:`orientation_at` picks, None as there; with
        ``yaw_known`` False only R's roll and pitch are the AHRS's measurement."""
        i = self._orientation_index(t_s, max_gap_s, causal)
        if i is None:
            return None
        return self.R_w_body[i], bool(self.yaw_known is None or self.yaw_known[i])

    def stated_sigma_rad(self, t_s: float, max_gap_s: float = 0.05, causal: bool = True) -> np.ndarray | None:
        """(3,) roll, pitch, yaw standard deviations the sample :meth:`orientation_sample` picks
        states for itself (NaN where it states none), None without such a sample."""
        i = self._orientation_index(t_s, max_gap_s, causal)
        if self.orientation_var_rad2 is None or i is None:
            return None
        v = self.orientation_var_rad2[i]
        return np.sqrt(np.where(np.isfinite(v) & (v >= 0), v, np.nan))


def with_yaw_of(R_tilt: np.ndarray, R_yaw: np.ndarray) -> np.ndarray:
    """(3, 3) rotation with the roll and pitch (ZYX) of ``R_tilt`` and the yaw of ``R_yaw``.

    Both are ENU <- body rotations; the yaw is the heading of the body x axis (ZYX), so
    Rz(yaw(R_yaw)) Rz(-yaw(R_tilt)) R_tilt keeps R_tilt's tilt exactly.
    """
    yaw_t = float(np.arctan2(R_tilt[1, 0], R_tilt[0, 0]))
    yaw_y = float(np.arctan2(R_yaw[1, 0], R_yaw[0, 0]))
    c, s = np.cos(yaw_y - yaw_t), np.sin(yaw_y - yaw_t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_tilt


__all__ = ["ImuStream", "UNKNOWN_YAW_VAR_RAD2", "with_yaw_of"]
