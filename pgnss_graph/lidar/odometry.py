"""LiDAR odometry with KISS-ICP, composed into relative body poses between GNSS epochs.

KISS-ICP registers each frame against its local map, deskewing with the per-point times when the
frames have them (it normalises them over the sweep and deskews to mid-sweep, so a frame's pose
belongs to ``stamp + (t_min + t_max) / 2``). Frame poses are interpolated on SE(3) at the GNSS
epoch times and turned into body-frame relative poses through the LiDAR extrinsics:

    T_bi_bj = T_body_lidar . T_odom_lidar(t_i)^-1 . T_odom_lidar(t_j) . T_body_lidar^-1

Frames that cannot be used (empty, NaN-only, too few points in range) are skipped with a reason.
An epoch pair whose interval is not covered by registered frames, or contains a gap longer than
``max_gap_s``, gets no relative pose: the motion model bridges it, never a made-up pose.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import gtsam
import numpy as np
from pydantic import BaseModel, ConfigDict

from ..datasets.ros_messages import unix_ns_to_gps
from ..datasets.rosbag_source import PointCloudFrame

log = logging.getLogger("pgnss_graph.lidar")


class OdometrySettings(BaseModel):
    """KISS-ICP options and the covariance model of the relative poses.

    The covariance of a relative pose over an interval with translation d (m) is diagonal in the
    Pose3 tangent [rot, trans]: sigma_rot = rot_floor + rot_per_m * d, sigma_trans = trans_floor
    + trans_per_m * d. Defaults from KISS-ICP on the built-in canyon against truth: over 1 s
    (about 7 m) the relative translation error is 4-8 cm and the rotation error 0.3-0.8 deg.
    """

    model_config = ConfigDict(extra="forbid")

    max_range_m: float = 100.0
    min_range_m: float = 1.0
    voxel_size_m: float | None = None  # None: KISS-ICP's default (max range / 100)
    deskew: bool = True
    min_points: int = 500
    max_gap_s: float = 0.5
    trans_floor_m: float = 0.02
    trans_per_m: float = 0.01
    rot_floor_rad: float = 5e-3
    rot_per_m: float = 1e-3


@dataclass
class FramePoses:
    """KISS-ICP poses of the registered frames.

    Attributes
    ----------
    t_s : (n,) GPS seconds each pose refers to (mid-sweep when deskewed)
    T_odom_lidar : (n, 4, 4) LiDAR pose in the odometry frame (the first frame's LiDAR frame)
    skipped : reasons for frames not registered
    kept : GNSS-epoch index -> deskewed points (m, 3) float32 of the frame nearest to that epoch,
        in the LiDAR frame (for scan-to-model matching)
    kept_ring : GNSS-epoch index -> ring index of each kept point (None when the frame has no
        ``ring`` field: features then find the scan lines themselves)
    seconds_per_frame : mean registration time
    """

    t_s: np.ndarray
    T_odom_lidar: np.ndarray
    skipped: list[str] = field(default_factory=list)
    kept: dict[int, np.ndarray] = field(default_factory=dict)
    kept_ring: dict[int, np.ndarray | None] = field(default_factory=dict)
    kept_t_s: dict[int, float] = field(default_factory=dict)
    seconds_per_frame: float = float("nan")

    def __len__(self) -> int:
        return int(self.t_s.size)

    def pose_at(self, t_s: float) -> np.ndarray | None:
        """(4, 4) T_odom_lidar interpolated on SE(3) at ``t_s``; None outside the registered span."""
        if len(self) == 0 or t_s < self.t_s[0] or t_s > self.t_s[-1]:
            return None
        j = int(np.searchsorted(self.t_s, t_s))
        if j == 0 or self.t_s[j] == t_s:
            return self.T_odom_lidar[j]
        t0, t1 = self.t_s[j - 1], self.t_s[j]
        a = gtsam.Pose3(self.T_odom_lidar[j - 1])
        b = gtsam.Pose3(self.T_odom_lidar[j])
        return a.compose(gtsam.Pose3.Expmap(gtsam.Pose3.Logmap(a.between(b)) * ((t_s - t0) / (t1 - t0)))).matrix()

    def max_gap_between(self, t0_s: float, t1_s: float) -> float:
        """Longest interval without a registered frame inside [t0, t1] (inf when not covered)."""
        if len(self) == 0 or t0_s < self.t_s[0] or t1_s > self.t_s[-1]:
            return float("inf")
        i0 = max(int(np.searchsorted(self.t_s, t0_s)) - 1, 0)
        i1 = min(int(np.searchsorted(self.t_s, t1_s)), len(self) - 1)
        return float(np.max(np.diff(self.t_s[i0:i1 + 1]))) if i1 > i0 else 0.0


@dataclass
class RelativePose:
    """Relative body pose from GNSS epoch ``k_prev`` to ``k`` with its tangent-space covariance."""

    k_prev: int
    k: int
    T_prev_curr: gtsam.Pose3
    covariance_6x6: np.ndarray


def run_kiss_icp(frames: Iterable[PointCloudFrame], settings: OdometrySettings | None = None,
                 keep_near_s: np.ndarray | None = None, keep_within_s: float = 0.06,
                 progress: Callable[[float], None] | None = None, n_expected: int | None = None) -> FramePoses:
    """Register frames with KISS-ICP.

    Parameters
    ----------
    frames : time-ordered frames (any source of :mod:`pgnss_graph.datasets`)
    keep_near_s : (m,) GPS times (GNSS epochs); the frame nearest to each, within
        ``keep_within_s``, is kept deskewed for scan matching
    """
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    s = settings or OdometrySettings()
    cfg = load_config(None)
    cfg.data.max_range, cfg.data.min_range, cfg.data.deskew = s.max_range_m, s.min_range_m, s.deskew
    if s.voxel_size_m is not None:
        cfg.mapping.voxel_size = s.voxel_size_m
    elif cfg.mapping.voxel_size is None:
        cfg.mapping.voxel_size = s.max_range_m / 100.0
    odo = KissICP(cfg)
    ts, poses, skipped = [], [], []
    kept, kept_ring, kept_t = {}, {}, {}
    keep = np.asarray(keep_near_s, float) if keep_near_s is not None else np.zeros(0)
    best_dt = np.full(keep.size, np.inf)
    t_reg = 0.0
    for n, fr in enumerate(frames):
        pts = np.asarray(fr.points, float)
        ok = np.isfinite(pts).all(axis=1)
        rng = np.linalg.norm(np.where(ok[:, None], pts, 0.0), axis=1)
        ok &= (rng >= s.min_range_m) & (rng <= s.max_range_m)
        t_stamp = unix_ns_to_gps(fr.stamp_ns)
        if ok.sum() < s.min_points:
            skipped.append(f"frame {n} (t={t_stamp:.2f}): {int(ok.sum())} usable points "
                           f"(< {s.min_points}); not registered")
            continue
        pts = pts[ok]
        if fr.time_s is not None and s.deskew:
            tt = np.asarray(fr.time_s, float)[ok]
            t_ref = t_stamp + 0.5 * (float(tt.min()) + float(tt.max()))
        else:
            tt = np.zeros(0)
            t_ref = t_stamp
        if ts and t_ref <= ts[-1]:
            skipped.append(f"frame {n} (t={t_ref:.3f}): time stamp not after the previous frame")
            continue
        t0 = time.perf_counter()
        deskewed, _ = odo.register_frame(pts, tt)
        t_reg += time.perf_counter() - t0
        ts.append(t_ref)
        poses.append(odo.last_pose.copy())
        if keep.size:
            dt = np.abs(keep - t_ref)
            better = (dt < best_dt) & (dt <= keep_within_s)
            for k in np.nonzero(better)[0]:
                kept[int(k)] = np.asarray(deskewed, np.float32)
                names = fr.fields.dtype.names or ()
                # KISS-ICP keeps the order of the points it gets (the range filter above is its own)
                kept_ring[int(k)] = (np.asarray(fr.fields["ring"])[ok] if "ring" in names
                                     and len(deskewed) == int(ok.sum()) else None)
                kept_t[int(k)] = t_ref
                best_dt[k] = dt[k]
        if progress is not None and n_expected:
            progress(min(n / n_expected, 1.0))
    for line in skipped[:5]:
        log.warning("odometry: %s", line)
    if len(skipped) > 5:
        log.warning("odometry: ... %d more frames skipped", len(skipped) - 5)
    return FramePoses(np.array(ts, float), np.array(poses, float).reshape(-1, 4, 4), skipped, kept,
                      kept_ring, kept_t, t_reg / max(len(ts), 1))


def relative_poses(fp: FramePoses, epoch_t_s: np.ndarray, R_body_lidar: np.ndarray,
                   t_body_lidar_m: np.ndarray, settings: OdometrySettings | None = None) -> list[RelativePose]:
    """Relative body poses between consecutive epochs covered by registered frames."""
    s = settings or OdometrySettings()
    T_bl = gtsam.Pose3(gtsam.Rot3(np.asarray(R_body_lidar, float)), gtsam.Point3(*np.asarray(t_body_lidar_m, float)))
    out = []
    prev = None
    for k, t in enumerate(np.asarray(epoch_t_s, float)):
        T = fp.pose_at(float(t))
        if T is None:
            prev = None
            continue
        T_ob = gtsam.Pose3(T).compose(T_bl.inverse())
        if prev is not None and fp.max_gap_between(prev[1], float(t)) <= s.max_gap_s:
            rel = prev[2].between(T_ob)
            d = float(np.linalg.norm(rel.translation()))
            sr = s.rot_floor_rad + s.rot_per_m * d
            st = s.trans_floor_m + s.trans_per_m * d
            out.append(RelativePose(prev[0], k, rel, np.diag([sr, sr, sr, st, st, st]) ** 2))
        prev = (k, float(t), T_ob)
    return out


__all__ = ["OdometrySettings", "FramePoses", "RelativePose", "run_kiss_icp", "relative_poses"]
