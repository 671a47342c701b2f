"""LiDAR odometry with KISS-ICP, composed into relative body poses between GNSS epochs.

KISS-ICP registers each frame against its local map, deskewing with the per-point times when the
frames have them (it normalises them over the sweep and deskews to mid-sweep, so a frame's pose
belongs to ``stamp + (t_min + t_max) / 2``). Frame poses are interpolated on SE(3) at the GNSS
epoch times and turned into body-frame relative poses through the LiDAR extrinsics:

    T_bi_bj = T_body_lidar . T_odom_lidar(t_i)^-1 . T_odom_lidar(t_j) . T_body_lidar^-1

Frames that cannot be used (empty, NaN-only, too few points in range) are skipped with a reason.
An epoch pair whose interval is not covered by registered frames, or contains a gap longer than
``max_gap_s``, gets no relative pose: the motion model bridges it, never a made-up pose.

:class:`KissIcpOdometry` registers frames one at a time as they arrive (the navigator's live
path); :func:`run_kiss_icp` runs it over a sequence. Both fill the same :class:`FramePoses`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Optional

import gtsam
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..datasets.ros_messages import unix_ns_to_gps
from ..datasets.rosbag_source import PointCloudFrame
from .budget import DEFAULT_MAX_POINTS, frame_ring, kept_column_gap_rad, thin_frame
from .degeneracy import RegistrationConstraint, scan_constraint

log = logging.getLogger("pgnss_graph.lidar")


class OdometrySettings(BaseModel):
    """KISS-ICP options and the covariance model of the relative poses.

    The covariance of a relative pose over an interval with translation d (m) is, in the Pose3
    tangent [rot, trans] of the body frame, a distance part plus a registration part:

    - diagonal sigma_rot = rot_floor + rot_per_m * d, sigma_trans = trans_floor + trans_per_m * d
      (from KISS-ICP on the built-in canyon against truth: over 1 s, about 7 m, the relative
      translation error is 4-8 cm and the rotation error 0.3-0.8 deg);
    - the sum over the interval's frames of each registration's covariance from the scan's
      point-to-plane information (``lidar.degeneracy``), ``information_sigma_m`` squared over the
      per-point information, carried to the interval's end and into the body frame. It is small
      where the scene constrains every direction; along a direction it does not (a corridor's
      axis, an open square's plane: ``lidar.degeneracy``) a frame carries no information
      (``free_sigma_m``) and the GNSS and the motion model decide. 0 turns it off.
    """

    model_config = ConfigDict(extra="forbid")

    max_range_m: float = 100.0
    min_range_m: float = 1.0
    # KISS-ICP's defaults are voxels of max range / 100 (1 m here), 20 points per voxel and a
    # convergence threshold of 1e-4: on one core of the built-in canyon (300 frames, 164 m against
    # truth) 36 ms a frame. 1.5 m voxels, 10 points and 5e-4: 30 ms with the same per-frame
    # translation error (median 1.8 vs 2.0 cm, p95 16 vs 18 cm). 2 m voxels would take 20 ms, but
    # on the real KITTI frames (tests/lidar/test_odometry.py) one step then comes out 14 % short
    # of the others (1.5 m: within 4.4 %, KISS-ICP's defaults 6.1 %). None: KISS-ICP's default.
    voxel_size_m: float | None = 1.5
    max_points_per_voxel: int = 10
    convergence_criterion: float = 5e-4
    # measured on the calibration canyon: every 2nd frame of 10 Hz raises fusion_fixed_lag's
    # zero-delay error from 0.89 to 1.22 m (smoothed 0.75 -> 1.10 m); 1 is the default
    every_nth_frame: int = Field(1, ge=1, description="register every n-th frame of the source (1: all)")
    max_points_per_frame: Optional[int] = Field(
        DEFAULT_MAX_POINTS, ge=1000, description="per-frame budget (lidar/budget.py): a denser frame keeps "
        "every k-th column, every beam; the default is a 32-beam 1024-column frame; null: every point")
    # A frame the budget thins is registered only out to the range where its kept columns are
    # this many map voxels apart (lidar/budget.py): on the 128-beam family_equator (every 3rd
    # column bin kept) ~58 m, which took its odometry from 70.6 to 44.0 ms a frame (taking turns
    # over the whole drive, benchmarks/bench_lidar_budget.py) at a per-frame error of 6.07
    # against 4.34 cm; a 64-beam frame's gap reaches one voxel beyond its 100 m range. A fixed
    # 60 m for every thinned frame was tried first: midtown (64 beams, 2 deg up, few far returns
    # and those hold its yaw) went from 0.96 to 1.82 m in fusion_batch. None: the whole range.
    thinned_gap_voxels: Optional[float] = Field(
        1.0, gt=0, description="a thinned frame is registered out to the range where its kept columns are "
        "this many KISS-ICP voxels apart (lidar/budget.py); null: the whole range")
    deskew: bool = True
    # KISS-ICP sums its normal equations in TBB reductions whose order follows the threads'
    # scheduling: the same frames gave poses 1e-13 apart in two processes, and that noise grew
    # into 0.01-0.02 m between two runs of a member's fusion. One thread makes a run repeatable
    # bit for bit (the benchmarks measure one core anyway). 0: all cores.
    max_threads: int = Field(1, ge=0, description="KISS-ICP's threads (1: runs repeat bit for bit; 0: all cores)")
    min_points: int = 500
    max_gap_s: float = 0.5
    trans_floor_m: float = 0.02
    trans_per_m: float = 0.01
    rot_floor_rad: float = 5e-3
    rot_per_m: float = 1e-3
    information_sigma_m: float = Field(0.005, ge=0, description="scale of the registration covariance (0: off)")
    max_frame_sigma_m: float = Field(2.0, gt=0, description="translation sigma a frame's information "
                                     "leaves at most (the regularisation of its inverse)")
    max_frame_sigma_rad: float = Field(0.05, gt=0, description="... and rotation sigma about an unconstrained axis")
    normal_neighbours: int = Field(10, ge=5)
    # directions with less information than this share of the strongest are free; an interval
    # whose worst frame has a translation eigenvalue ratio below it is reported degenerate (a
    # constructed corridor: 0.002, a street with cross walls: 0.39)
    degenerate_below: float = Field(0.05, gt=0, lt=1)
    # ... or worth fewer planar points than this (lidar.degeneracy: KISS-ICP frames of the 16-beam
    # open area reach 12.7 at most, those of the 16-beam canyon 48 at least, the real KITTI scans 71)
    min_support: float = Field(20.0, ge=0, description="planar points' worth of information a "
                               "direction needs to count as constrained (0: the share alone)")
    # ... and there a frame has no information: KISS-ICP's error along it was 15-100 % of the
    # motion, the same from frame to frame (the 2 m of max_frame_sigma_m, summed over ten frames
    # as if independent, left a corridor's standing-still odometry 6 m against 10 m travelled)
    free_sigma_m: float = Field(100.0, gt=0, description="translation sigma of a frame along a "
                                "direction its scan does not constrain")


class FramePoses:
    """KISS-ICP poses of the registered frames, growing frame by frame.

    Attributes
    ----------
    t_s : (n,) GPS seconds each pose refers to (mid-sweep when deskewed)
    T_odom_lidar : (n, 4, 4) LiDAR pose in the odometry frame (the first frame's LiDAR frame)
    information_6x6 : (n, 6, 6) each registration's point-to-plane information per point
        (``lidar.degeneracy``; NaN where not computed);  degeneracy : (n,) its eigenvalue ratio
    n_planar : (n,) planar points each information is the mean over (-1 where not known)
    skipped : reasons for frames not registered;  seconds_per_frame : mean registration time
    """

    def __init__(self, t_s: np.ndarray | None = None, T_odom_lidar: np.ndarray | None = None,
                 skipped: list[str] | None = None, seconds_per_frame: float = float("nan"),
                 information_6x6: np.ndarray | None = None, n_planar: np.ndarray | None = None) -> None:
        t = np.zeros(0) if t_s is None else np.asarray(t_s, float)
        T = np.zeros((0, 4, 4)) if T_odom_lidar is None else np.asarray(T_odom_lidar, float).reshape(-1, 4, 4)
        self._t, self._T, self._n = t.copy(), T.copy(), int(t.size)
        H = np.full((t.size, 6, 6), np.nan) if information_6x6 is None else np.asarray(information_6x6, float)
        if H.shape != (t.size, 6, 6):
            raise ValueError(f"information_6x6 has shape {H.shape}, expected ({t.size}, 6, 6)")
        self._H = H.copy()
        self._np = np.full(t.size, -1.0) if n_planar is None else np.asarray(n_planar, float).reshape(t.size).copy()
        self._deg = np.array([_degeneracy(h) for h in H]) if t.size else np.zeros(0)
        self.skipped = list(skipped or [])
        self.seconds_per_frame = seconds_per_frame

    def __len__(self) -> int:
        return self._n

    @property
    def t_s(self) -> np.ndarray:
        return self._t[: self._n]

    @property
    def T_odom_lidar(self) -> np.ndarray:
        return self._T[: self._n]

    @property
    def information_6x6(self) -> np.ndarray:
        return self._H[: self._n]

    @property
    def degeneracy(self) -> np.ndarray:
        return self._deg[: self._n]

    @property
    def n_planar(self) -> np.ndarray:
        return self._np[: self._n]

    def constraint(self, i: int) -> RegistrationConstraint | None:
        """What frame ``i``'s scan constrains (None where its information was not computed)."""
        h = self._H[i]
        return RegistrationConstraint(h, int(self._np[i])) if np.isfinite(h).all() else None

    def append(self, t_s: float, T: np.ndarray, information_6x6: np.ndarray | None = None,
               n_planar: int = -1) -> None:
        if self._n == self._t.size:  # amortised growth: a live run appends 10 poses a second
            cap = max(64, 2 * self._n)
            t, TT, H, D = np.zeros(cap), np.zeros((cap, 4, 4)), np.full((cap, 6, 6), np.nan), np.ones(cap)
            P = np.full(cap, -1.0)
            t[: self._n], TT[: self._n] = self._t[: self._n], self._T[: self._n]
            H[: self._n], D[: self._n], P[: self._n] = self._H[: self._n], self._deg[: self._n], self._np[: self._n]
            self._t, self._T, self._H, self._deg, self._np = t, TT, H, D, P
        self._t[self._n], self._T[self._n] = t_s, T
        h = np.full((6, 6), np.nan) if information_6x6 is None else np.asarray(information_6x6, float)
        self._H[self._n], self._deg[self._n], self._np[self._n] = h, _degeneracy(h), n_planar
        self._n += 1

    def registration_covariance(self, t0_s: float, t1_s: float, T_body_lidar: gtsam.Pose3,
                                settings: "OdometrySettings", n: int | None = None,
                                max_extrapolation_s: float = 0.0) -> tuple[np.ndarray, float, int, int]:
        """(6, 6) covariance in the body tangent at ``t1_s`` of the motion from ``t0_s`` to
        ``t1_s`` that the registrations of the frames in (t0, t1] leave open, their worst
        degeneracy, how many frames had information and how many of those left a direction
        free. A frame's error moves every later pose, so its covariance is carried to ``t1_s``
        by the adjoint of the motion after it."""
        n = self._n if n is None else n
        t = self._t[:n]
        out = np.zeros((6, 6))
        if settings.information_sigma_m <= 0 or n == 0:
            return out, 1.0, 0, 0
        # frames after t0 up to t1 (a microsecond: GPS seconds near 1.4e9 resolve 0.2 us, not 1 ns)
        i0 = int(np.searchsorted(t, t0_s + 1e-6, side="left"))
        i1 = int(np.searchsorted(t, t1_s + 1e-6, side="right"))
        idx = list(range(i0, i1)) or [min(i0, n - 1)]
        T1 = self.pose_at(t1_s, max_extrapolation_s, n)
        if T1 is None:
            T1 = self._T[n - 1]
        Ad_bl = T_body_lidar.AdjointMap()
        worst, used, free = 1.0, 0, 0
        for i in idx:
            rc = self.constraint(i)
            if rc is None:
                continue
            cov = rc.covariance_6x6(settings.information_sigma_m, settings.max_frame_sigma_m,
                                    settings.max_frame_sigma_rad, settings.degenerate_below,
                                    settings.min_support, settings.free_sigma_m)
            D_inv = gtsam.Pose3(np.linalg.inv(self._T[i]) @ T1).inverse()
            A = Ad_bl @ D_inv.AdjointMap()
            out += A @ cov @ A.T
            worst = min(worst, float(self._deg[i]))
            used += 1
            free += int(rc.weak_directions(settings.degenerate_below, settings.min_support).shape[1] > 0)
        return 0.5 * (out + out.T), worst, used, free

    def pose_at(self, t_s: float, max_extrapolation_s: float = 0.0, n: int | None = None) -> np.ndarray | None:
        """(4, 4) T_odom_lidar interpolated on SE(3) at ``t_s`` from the first ``n`` poses (all by
        default); None outside their span, except up to ``max_extrapolation_s`` after the last
        (at the last two poses' rate)."""
        n = self._n if n is None else n
        if n == 0:
            return None
        t = self._t[:n]
        if t_s < t[0] - 1e-9:
            return None
        if t_s > t[-1]:
            if t_s - t[-1] <= 1e-9:
                return self._T[n - 1]
            if t_s - t[-1] > max_extrapolation_s + 1e-9 or n < 2:
                return None
            a, b = gtsam.Pose3(self._T[n - 2]), gtsam.Pose3(self._T[n - 1])
            u = (t_s - t[-1]) / max(t[-1] - t[-2], 1e-6)
            return b.compose(gtsam.Pose3.Expmap(gtsam.Pose3.Logmap(a.between(b)) * u)).matrix()
        j = int(np.searchsorted(t, t_s))
        if j == 0 or t[j] == t_s:
            return self._T[j]
        a, b = gtsam.Pose3(self._T[j - 1]), gtsam.Pose3(self._T[j])
        u = (t_s - t[j - 1]) / (t[j] - t[j - 1])
        return a.compose(gtsam.Pose3.Expmap(gtsam.Pose3.Logmap(a.between(b)) * u)).matrix()

    def max_gap_between(self, t0_s: float, t1_s: float, n: int | None = None) -> float:
        """Longest interval without a registered frame inside [t0, t1] (inf when not covered)."""
        n = self._n if n is None else n
        t = self._t[:n]
        if n == 0 or t0_s < t[0] - 1e-9 or t1_s > t[-1] + 1e-9:
            return float("inf")
        i0 = max(int(np.searchsorted(t, t0_s)) - 1, 0)
        i1 = min(int(np.searchsorted(t, t1_s)), n - 1)
        return float(np.max(np.diff(t[i0:i1 + 1]))) if i1 > i0 else 0.0


def _degeneracy(H: np.ndarray) -> float:
    return RegistrationConstraint(H, 1).degeneracy if np.isfinite(H).all() else 1.0


@dataclass
class RelativePose:
    """Relative body pose from GNSS epoch ``k_prev`` to ``k`` with its tangent-space covariance
    ([rot (rad), trans (m)], body frame at ``k``); ``degeneracy``: the worst translation
    eigenvalue ratio of the interval's registrations (1 when not computed); ``free_frames``:
    registrations of the interval that left a translation direction free (``lidar.degeneracy``)."""

    k_prev: int
    k: int
    T_prev_curr: gtsam.Pose3
    covariance_6x6: np.ndarray
    degeneracy: float = 1.0
    free_frames: int = 0

    @property
    def degenerate(self) -> bool:
        """A registration of the interval left a direction free."""
        return self.free_frames > 0


def relative_pose(fp: FramePoses, T_body_lidar: gtsam.Pose3, k_prev: int, t_prev_s: float, k: int, t_s: float,
                  settings: OdometrySettings, max_extrapolation_s: float = 0.0,
                  n: int | None = None) -> RelativePose | None:
    """The body motion from ``t_prev_s`` to ``t_s`` by the first ``n`` registered frames,
    T_bi_bj = T_body_lidar T_odom_lidar(t_i)^-1 T_odom_lidar(t_j) T_body_lidar^-1, with its
    covariance; None when they do not cover the interval without a gap over ``max_gap_s``."""
    A = fp.pose_at(t_prev_s, max_extrapolation_s, n)
    B = fp.pose_at(t_s, max_extrapolation_s, n)
    if A is None or B is None:
        return None
    t_last = fp.t_s[(n if n is not None else len(fp)) - 1]
    if fp.max_gap_between(t_prev_s, min(t_s, t_last), n) > settings.max_gap_s:
        return None
    inv = T_body_lidar.inverse()
    rel = gtsam.Pose3(A).compose(inv).between(gtsam.Pose3(B).compose(inv))
    d = float(np.linalg.norm(rel.translation()))
    sr = settings.rot_floor_rad + settings.rot_per_m * d
    st = settings.trans_floor_m + settings.trans_per_m * d
    reg, worst, _, free = fp.registration_covariance(t_prev_s, t_s, T_body_lidar, settings, n, max_extrapolation_s)
    return RelativePose(k_prev, k, rel, np.diag([sr, sr, sr, st, st, st]) ** 2 + reg, worst, free)


def relative_poses(fp: FramePoses, epoch_t_s: np.ndarray, R_body_lidar: np.ndarray,
                   t_body_lidar_m: np.ndarray, settings: OdometrySettings | None = None) -> list[RelativePose]:
    """Relative body poses between consecutive epochs covered by registered frames."""
    s = settings or OdometrySettings()
    T_bl = gtsam.Pose3(gtsam.Rot3(np.asarray(R_body_lidar, float)), gtsam.Point3(*np.asarray(t_body_lidar_m, float)))
    t = np.asarray(epoch_t_s, float)
    out = []
    for k in range(1, t.size):
        r = relative_pose(fp, T_bl, k - 1, float(t[k - 1]), k, float(t[k]), s)
        if r is not None:
            out.append(r)
    return out


class KissIcpOdometry:
    """KISS-ICP registering frames one by one as they arrive.

    ``register(frame, index)`` returns the deskewed points (float32, LiDAR frame, the input's
    order, after the per-frame budget ``max_points_per_frame``) and the ring index of each (None
    when the frame has none), or None for a frame it skips (the reason joins ``poses.skipped``)."""

    def __init__(self, settings: OdometrySettings | None = None) -> None:
        from kiss_icp.config import load_config
        from kiss_icp.kiss_icp import KissICP

        s = self.s = settings or OdometrySettings()
        cfg = load_config(None)
        cfg.data.max_range, cfg.data.min_range, cfg.data.deskew = s.max_range_m, s.min_range_m, s.deskew
        if s.voxel_size_m is not None:
            cfg.mapping.voxel_size = s.voxel_size_m
        elif cfg.mapping.voxel_size is None:
            cfg.mapping.voxel_size = s.max_range_m / 100.0
        cfg.mapping.max_points_per_voxel = s.max_points_per_voxel
        cfg.registration.convergence_criterion = s.convergence_criterion
        cfg.registration.max_num_threads = s.max_threads
        self._icp = KissICP(cfg)
        self.poses = FramePoses()
        self._seconds: list[float] = []

    def register(self, fr: PointCloudFrame, index: int,
                 column_gap_rad: float | None = None) -> tuple[np.ndarray, np.ndarray | None] | None:
        """``column_gap_rad``: the azimuth between the columns the per-frame budget kept of
        ``fr``, for a caller that thinned it before (as the navigator's LiDAR does,
        ``lidar.budget.kept_column_gap_rad``); None: ``fr`` is thinned here by this odometry's
        own budget, when it is over it."""
        s = self.s
        if index % s.every_nth_frame:
            return None  # decimated by configuration, not a bad frame
        if column_gap_rad is None and s.max_points_per_frame is not None:
            column_gap_rad = kept_column_gap_rad(np.asarray(fr.points), frame_ring(fr), s.max_points_per_frame)
        fr = thin_frame(fr, s.max_points_per_frame)
        # the registration's range; the deskewed frame returned, which the walls' heights, the
        # features and the match's scan use, keeps max_range_m
        reg_range_m = s.max_range_m
        if column_gap_rad is not None and s.thinned_gap_voxels is not None:
            voxel_m = self._icp.config.mapping.voxel_size
            reg_range_m = min(reg_range_m, s.thinned_gap_voxels * voxel_m / column_gap_rad)
        pts = np.asarray(fr.points, float)
        ok = np.isfinite(pts).all(axis=1)
        rng = np.linalg.norm(np.where(ok[:, None], pts, 0.0), axis=1)
        ok &= (rng >= s.min_range_m) & (rng <= s.max_range_m)
        t_stamp = unix_ns_to_gps(fr.stamp_ns)
        n_reg = int(np.count_nonzero(ok & (rng <= reg_range_m)))
        if n_reg < s.min_points:
            self._skip(f"frame {index} (t={t_stamp:.2f}): {n_reg} usable points (< {s.min_points})"
                       + (f" within {reg_range_m:g} m" if reg_range_m < s.max_range_m else "") + "; not registered")
            return None
        kept = pts[ok]
        if fr.time_s is not None and s.deskew:
            tt = np.asarray(fr.time_s, float)[ok]
            t_ref = t_stamp + 0.5 * (float(tt.min()) + float(tt.max()))
        else:
            tt = np.zeros(0)
            t_ref = t_stamp
        if len(self.poses) and t_ref <= self.poses.t_s[-1]:
            self._skip(f"frame {index} (t={t_ref:.3f}): time stamp not after the previous frame")
            return None
        t0 = time.perf_counter()
        if reg_range_m < s.max_range_m:
            deskewed, source, fine = register_within(self._icp, kept, tt, reg_range_m)
        else:
            deskewed, source = self._icp.register_frame(kept, tt)
            fine = None
        info, n_planar = None, -1
        if s.information_sigma_m > 0:
            if fine is None:
                from kiss_icp.voxelization import voxel_down_sample

                fine = voxel_down_sample(np.asarray(deskewed, float), 0.5 * self._icp.config.mapping.voxel_size)
            rc = scan_constraint(fine, source, s.normal_neighbours)
            info, n_planar = rc.information_6x6, rc.n_planar
        self._seconds.append(time.perf_counter() - t0)
        self.poses.append(t_ref, self._icp.last_pose.copy(), info, n_planar)
        self.poses.seconds_per_frame = float(np.mean(self._seconds))
        ring = frame_ring(fr)
        ring = ring[ok] if ring is not None and len(deskewed) == len(kept) else None
        return np.asarray(deskewed, np.float32), ring

    def _skip(self, why: str) -> None:
        self.poses.skipped.append(why)
        log.warning("odometry: %s", why)


def register_within(icp, points: np.ndarray, times: np.ndarray,
                    range_m: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """KISS-ICP's ``register_frame`` (kiss-icp 1.3, step for step) on the deskewed points within
    ``range_m`` of the sensor (None: all of them, which is ``register_frame`` itself:
    ``tests/lidar/test_budget.py`` holds the two to the bit), returning every deskewed point.

    Written here because ``register_frame`` registers on, and returns, the same points: a thinned
    frame's far returns cost the registration (``OdometrySettings.thinned_gap_voxels``) but
    still show the walls and the towers the city-model match needs. Returns the deskewed frame
    (n, 3; the input's order, KISS-ICP's own range limits applied), the registration's source
    points and its map points of this frame (KISS-ICP's ``frame_downsample``), LiDAR frame.
    """
    frame = icp.preprocessor.preprocess(points, times, icp.last_delta)
    near = frame if range_m is None else frame[np.linalg.norm(frame, axis=1) <= range_m]
    source, frame_downsample = icp.voxelize(near)
    sigma = icp.adaptive_threshold.get_threshold()
    initial_guess = icp.last_pose @ icp.last_delta
    new_pose = icp.registration.align_points_to_map(points=source, voxel_map=icp.local_map,
                                                    initial_guess=initial_guess,
                                                    max_correspondance_distance=3 * sigma, kernel=sigma)
    icp.adaptive_threshold.update_model_deviation(np.linalg.inv(initial_guess) @ new_pose)
    icp.local_map.update(frame_downsample, new_pose)
    icp.last_delta = np.linalg.inv(icp.last_pose) @ new_pose
    icp.last_pose = new_pose
    return frame, source, frame_downsample


def run_kiss_icp(frames: Iterable[PointCloudFrame], settings: OdometrySettings | None = None,
                 progress: Callable[[float], None] | None = None, n_expected: int | None = None) -> FramePoses:
    """Register a sequence of frames with KISS-ICP (:class:`KissIcpOdometry` over each)."""
    odo = KissIcpOdometry(settings)
    for n, fr in enumerate(frames):
        odo.register(fr, n)
        if progress is not None and n_expected:
            progress(min(n / n_expected, 1.0))
    return odo.poses


__all__ = ["OdometrySettings", "FramePoses", "RelativePose", "KissIcpOdometry", "run_kiss_icp", "relative_pose",
           "relative_poses"]
