"""The LiDAR side of the navigator's front end: odometry, per-epoch scan products, city-model matches.

Frames arrive one by one. Each is registered by KISS-ICP (deskewed with its per-point times;
the pose belongs to mid-sweep), so the odometry pose of any time up to the newest frame's is
known by interpolation on SE(3) (and, for at most ``max_extrapolation_s``, extrapolation). At a
GNSS epoch t the front end takes the newest frame stamped at or before t and derives what the
estimators ask of it, only as configured:

- ``walls``: building walls in the sensor frame (perception, Wen et al.);
- ``scan`` and ``features``: the deskewed frame on a 0.3 m grid and its surface/edge features
  (scan-to-model matching and its covariance, Shetty & Gao eqs. 2-14);
- the relative body pose between two epoch times (``BetweenFactorPose3``; an interval without
  registered frames or with a gap over ``max_gap_s`` gets none).

None of this depends on an estimate, so one pass over a data set can be recorded
(:class:`LidarRecording`, cached on disk by :mod:`pgnss_graph.pipeline`) and replayed by
:class:`RecordedLidar` to every estimator of a run: the replay answers only from frames whose
events have arrived, exactly what the live :class:`LiveLidar` would have computed, which the
cut-the-inputs test checks. :class:`CityModelMatcher` matches an epoch's scan against the city
model from a pose guess (that part depends on the estimate, so each estimator runs its own).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import gtsam
import numpy as np
from pydantic import BaseModel, ConfigDict

from ..lidar.budget import frame_ring, kept_column_gap_rad, thin_frame
from ..lidar.features import FeatureSettings, Features, extract_features
from ..lidar.odometry import FramePoses, KissIcpOdometry, OdometrySettings, RelativePose, relative_pose
from .events import LidarEvent

#: frames stamped this little after an epoch count as at the epoch (float stamps from ns)
STAMP_TOLERANCE_S = 1e-6


@dataclass
class LidarEpoch:
    """What the newest frame at or before an epoch gives it.

    Attributes
    ----------
    frame_index : index of the frame in its source
    stamp_s : sweep start (GPS s);  t_ref_s : the time its odometry pose and deskewed points refer to
    walls : perception walls in the sensor frame (``perception.frontend.FrameWalls``) or None
    scan_m : (m, 3) float32 deskewed points on a 0.3 m grid, LiDAR frame, or None
    features : surface/edge features of the deskewed frame, or None
    """

    frame_index: int
    stamp_s: float
    t_ref_s: float
    walls: object | None = None
    scan_m: np.ndarray | None = None
    features: Features | None = None


class LidarProducts(BaseModel):
    """Which per-epoch products to compute (each costs 20-70 ms per epoch)."""

    model_config = ConfigDict(extra="forbid")
    walls: bool = True
    scan: bool = True


class _LidarBase:
    """Shared queries of the live and the recorded LiDAR (odometry poses, relative poses)."""

    def __init__(self, T_body_lidar: np.ndarray, settings: OdometrySettings | None) -> None:
        self.T_body_lidar = np.asarray(T_body_lidar, float)
        self._T_bl = gtsam.Pose3(self.T_body_lidar)
        self.s = settings or OdometrySettings()
        self.poses = FramePoses()
        self.max_extrapolation_s = 0.1

    def _n(self) -> int:
        return len(self.poses)

    def body_pose(self, t_s: float) -> gtsam.Pose3 | None:
        """T_odom_body at ``t_s`` from the frames registered so far (None where they do not reach)."""
        T = self.poses.pose_at(t_s, self.max_extrapolation_s, self._n())
        return None if T is None else gtsam.Pose3(T).compose(self._T_bl.inverse())

    def relative(self, k_prev: int, t_prev_s: float, k: int, t_s: float) -> RelativePose | None:
        """Relative body pose from epoch time ``t_prev_s`` to ``t_s`` with its covariance, or None
        when the registered frames do not cover the interval without a gap over ``max_gap_s``."""
        if self._n() == 0:
            return None
        return relative_pose(self.poses, self._T_bl, k_prev, t_prev_s, k, t_s, self.s,
                             self.max_extrapolation_s, self._n())

    def information_at(self, t_ref_s: float) -> np.ndarray | None:
        """(6, 6) registration information of the frame registered at ``t_ref_s`` (None if unknown)."""
        rc = self.constraint_at(t_ref_s)
        return None if rc is None else rc.information_6x6

    def constraint_at(self, t_ref_s: float):
        """What the scan of the frame registered at ``t_ref_s`` constrains
        (``lidar.degeneracy.RegistrationConstraint``; None if unknown)."""
        n = self._n()
        if n == 0:
            return None
        i = int(np.argmin(np.abs(self.poses.t_s[:n] - t_ref_s)))
        if abs(self.poses.t_s[i] - t_ref_s) > 1e-6:
            return None
        return self.poses.constraint(i)

    def epoch_to_frame(self, t_epoch_s: float, t_frame_s: float) -> np.ndarray | None:
        """(4, 4) LiDAR motion from the epoch time to the frame's reference time (odometry);
        identity when only the first frame is known and it is within one sweep of the epoch
        (no motion is known yet: at 10 m/s that costs up to 0.5 m)."""
        T_ep = self.poses.pose_at(t_epoch_s, self.max_extrapolation_s, self._n())
        T_fr = self.poses.pose_at(t_frame_s, self.max_extrapolation_s, self._n())
        if T_ep is None and T_fr is not None and self._n() == 1 and abs(t_frame_s - t_epoch_s) <= 0.1 + 1e-6:
            return np.eye(4)
        if T_ep is None or T_fr is None:
            return None
        return np.linalg.inv(T_ep) @ T_fr


class LiveLidar(_LidarBase):
    """KISS-ICP over frames as they arrive, and per-epoch products of the newest frame.

    Parameters
    ----------
    T_body_lidar : (4, 4) LiDAR pose in the body frame
    products : which per-epoch products to compute
    max_frame_age_s : an epoch takes the newest frame only when it started this recently
    """

    def __init__(self, T_body_lidar: np.ndarray, settings: OdometrySettings | None = None,
                 products: LidarProducts | None = None, feature_settings: FeatureSettings | None = None,
                 perception_configs: tuple | None = None, max_frame_age_s: float = 0.2,
                 odometry: bool = True) -> None:
        super().__init__(T_body_lidar, settings)
        self.products = products or LidarProducts()
        self.feature_settings = feature_settings or FeatureSettings()
        self.perception_configs = perception_configs
        self.max_frame_age_s = max_frame_age_s
        # frames reach the odometry already thinned (on_frame), once: a thinned frame can be a
        # little over the budget (96 x 1024: 32,832 returns), and the odometry's own budget would
        # halve it again, fewer points than the walls and the match see
        self._odo = (KissIcpOdometry(self.s.model_copy(update={"max_points_per_frame": None}))
                     if odometry else None)
        if self._odo is not None:
            self.poses = self._odo.poses
        self._latest: tuple | None = None  # (index, stamp_s, t_ref_s, raw points, deskewed, ring, raw points' ring)
        self._products: dict[int, LidarEpoch] = {}
        self.keep_all = False  # keep every epoch's products (recording), not only the newest
        self.all_products: dict[int, LidarEpoch] = {}
        self.frame_index: list[int] = []  # source index of each registered frame
        self.frame_stamp_s: list[float] = []

    @property
    def skipped(self) -> list[str]:
        return self.poses.skipped

    def on_frame(self, ev: LidarEvent) -> None:
        # the budget before anything: odometry, walls and the match's scan see the same points
        fr = thin_frame(ev.frame, self.s.max_points_per_frame)
        raw_ring = frame_ring(fr)
        if self._odo is not None:
            gap = None  # the odometry's range rule needs the kept columns' gap, from the frame as it came
            if fr is not ev.frame:
                gap = kept_column_gap_rad(np.asarray(ev.frame.points), frame_ring(ev.frame),
                                          self.s.max_points_per_frame)
            got = self._odo.register(fr, ev.index, column_gap_rad=gap)
            if got is None:
                return
            deskewed, ring = got
            t_ref = float(self.poses.t_s[-1])
        else:  # no odometry: the raw frame, at its stamp
            deskewed, ring = np.asarray(fr.points, np.float32), raw_ring
            t_ref = float(ev.t_s)
            self.poses.append(t_ref, np.eye(4))
        self.frame_index.append(int(ev.index))
        self.frame_stamp_s.append(float(ev.t_s))
        self._latest = (int(ev.index), float(ev.t_s), t_ref, np.asarray(fr.points, float), deskewed, ring, raw_ring)

    def at_epoch(self, t_s: float) -> LidarEpoch | None:
        """Products of the newest registered frame stamped at or before ``t_s`` (None if none
        started within ``max_frame_age_s``)."""
        if self._latest is None:
            return None
        idx, stamp, t_ref, raw, desk, ring, raw_ring = self._latest
        if stamp > t_s + STAMP_TOLERANCE_S or t_s - stamp > self.max_frame_age_s:
            return None
        if idx in self._products:
            return self._products[idx]
        out = LidarEpoch(idx, stamp, t_ref)
        if self.products.walls:
            from ..perception.frontend import detect_walls
            from ..perception.segmentation import SegmentationConfig
            from ..perception.surfaces import SurfaceConfig

            seg, surf = self.perception_configs or (SegmentationConfig(), SurfaceConfig())
            out.walls = detect_walls(raw, seg, surf, raw_ring)
        if self.products.scan:
            from ..open3d_loader import open3d

            o3d = open3d()
            out.features = extract_features(np.asarray(desk, float), ring, self.feature_settings)
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(desk, float)))
            out.scan_m = np.asarray(pc.voxel_down_sample(0.3).points, np.float32)
        self._products = {idx: out}
        if self.keep_all:
            self.all_products[idx] = out
        return out

    @property
    def seconds_per_frame(self) -> float:
        return self.poses.seconds_per_frame


@dataclass
class LidarRecording:
    """One live pass over a LiDAR source, for replay (``RecordedLidar``).

    Attributes
    ----------
    t_ref_s, T_odom_lidar : (n,), (n, 4, 4) registered frames' odometry poses
    frame_index : (n,) source index of each registered frame;  stamp_s : (n,) their stamps
    epochs : source frame index -> the products an epoch took from that frame
    skipped : reasons for frames not registered;  seconds_per_frame : mean KISS-ICP time
    information_6x6 : (n, 6, 6) each registration's point-to-plane information (None: not computed)
    n_planar : (n,) planar points behind each information (None: not known)
    """

    t_ref_s: np.ndarray
    T_odom_lidar: np.ndarray
    frame_index: np.ndarray
    stamp_s: np.ndarray
    epochs: dict[int, LidarEpoch]
    skipped: list[str] = field(default_factory=list)
    seconds_per_frame: float = float("nan")
    product_seconds: float = float("nan")
    information_6x6: np.ndarray | None = None  # (n, 6, 6) per registered frame (lidar.degeneracy)
    n_planar: np.ndarray | None = None

    @classmethod
    def record(cls, events, epoch_times_s: np.ndarray, live: LiveLidar, progress=None,
               n_expected: int | None = None) -> "LidarRecording":
        """Run ``live`` over LiDAR ``events`` (time-ordered), taking each epoch's products where
        a live navigator would: at the epoch, from the frames that arrived before it."""
        t_ep = np.sort(np.asarray(epoch_times_s, float))
        live.keep_all = True
        e = 0
        t_prod = 0.0
        n = 0
        for ev in events:
            while e < t_ep.size and t_ep[e] < ev.t_s - STAMP_TOLERANCE_S:
                t0 = time.perf_counter()
                live.at_epoch(float(t_ep[e]))
                t_prod += time.perf_counter() - t0
                e += 1
            live.on_frame(ev)
            n += 1
            if progress is not None and n_expected:
                progress(min(n / n_expected, 1.0))
        while e < t_ep.size:
            live.at_epoch(float(t_ep[e]))
            e += 1
        return cls(live.poses.t_s.copy(), live.poses.T_odom_lidar.copy(),
                   np.array(live.frame_index, int), np.array(live.frame_stamp_s, float),
                   dict(live.all_products), list(live.skipped),
                   live.seconds_per_frame, t_prod / max(t_ep.size, 1), live.poses.information_6x6.copy(),
                   live.poses.n_planar.copy())


class RecordedLidar(_LidarBase):
    """A :class:`LidarRecording` replayed: answers only from frames whose events have arrived."""

    def events(self):
        """Stamp-only LiDAR events of the recorded frames (the replay needs no points)."""
        for i, t in zip(self.rec.frame_index, self.rec.stamp_s):
            yield LidarEvent(float(t), None, int(i))

    def __init__(self, rec: LidarRecording, T_body_lidar: np.ndarray, settings: OdometrySettings | None = None,
                 max_frame_age_s: float = 0.2) -> None:
        super().__init__(T_body_lidar, settings)
        self.rec = rec
        self.poses = FramePoses(rec.t_ref_s, rec.T_odom_lidar, information_6x6=rec.information_6x6,
                                n_planar=getattr(rec, "n_planar", None))
        self._seen = 0  # registered frames whose events have arrived
        self._last: tuple[int, float] | None = None  # (index, stamp) of the newest registered frame seen
        self.max_frame_age_s = max_frame_age_s
        self.skipped = rec.skipped
        self.seconds_per_frame = rec.seconds_per_frame

    def _n(self) -> int:
        return self._seen

    def on_frame(self, ev: LidarEvent) -> None:
        n = self._seen
        while n < self.rec.frame_index.size and self.rec.frame_index[n] <= ev.index:
            n += 1
        if n > self._seen and self.rec.frame_index[n - 1] == ev.index:
            self._last = (int(ev.index), float(ev.t_s))
        self._seen = n

    def at_epoch(self, t_s: float) -> LidarEpoch | None:
        if self._last is None:
            return None
        idx, stamp = self._last
        if stamp > t_s + STAMP_TOLERANCE_S or t_s - stamp > self.max_frame_age_s:
            return None
        return self.rec.epochs.get(idx)


__all__ = ["LidarEpoch", "LidarProducts", "LiveLidar", "LidarRecording", "RecordedLidar", "STAMP_TOLERANCE_S"]
