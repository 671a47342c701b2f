"""Perception over a whole data set: one LiDAR frame per GNSS epoch, NLOS decisions per record.

Decimation: only the LiDAR frame nearest each GNSS epoch is processed (1 of 10 at 10 Hz LiDAR and
1 Hz GNSS): decisions are needed at GNSS epochs only, and the wall map carries walls between
frames. Frames more than ``max_frame_offset_s`` from their epoch are not used (the epoch keeps
its uncorrected measurements).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..citymodel.footprints import Footprint
from ..datasets.ros_messages import unix_ns_to_gps
from ..datasets.lidar_files import iter_frames
from ..datasets.rosbag_source import read_imu
from ..frames import EnuFrame, azimuth_elevation
from ..gnss.observables import CodeObservables
from ..gnss.time import gps_seconds
from .cn0_model import Cn0Envelope
from .frontend import PerceptionFrontEnd
from .height import HeightSource
from .nlos import CORRECTED, DOWNWEIGHTED, EXCLUDED, LOS, NlosConfig, NoReflector
from .segmentation import SegmentationConfig
from .surfaces import SurfaceConfig
from .skyplot import TopEdges

log = logging.getLogger("pgnss_graph.perception")


@dataclass
class EpochView:
    """What the perception saw at one epoch (for skyplots)."""

    t_s: float
    edges: TopEdges
    sat: np.ndarray
    az_rad: np.ndarray
    el_rad: np.ndarray
    action: np.ndarray


@dataclass
class PerceptionResult:
    """Per code-observable record: the decision, the correction and its variance."""

    action: np.ndarray
    nlos: np.ndarray
    excess_m: np.ndarray
    extra_var_m2: np.ndarray
    evaluated: np.ndarray
    views: dict[int, EpochView] = field(default_factory=dict)
    frames_used: int = 0
    frames_skipped: list[str] = field(default_factory=list)
    seconds_per_frame: float = float("nan")

    def corrected_epochs(self, co: CodeObservables) -> np.ndarray:
        """(n_epochs,) whether any record of the epoch was corrected."""
        out = np.zeros(co.n_epochs, bool)
        out[co.epoch[self.action == "corrected"]] = True
        return out


def perceive(bag: Path, co: CodeObservables, pose_t_s: np.ndarray, R_enu_body: np.ndarray,
             t_enu_body_m: np.ndarray, frame: EnuFrame, lever_arm_m: np.ndarray,
             R_body_lidar: np.ndarray, t_body_lidar_m: np.ndarray, footprints: list[Footprint],
             default_height_m: float = 40.0, nlos_cfg: NlosConfig | None = None,
             cn0_deficit_db: float | None = 3.0, elev_mask_deg: float = 15.0,
             lidar_topic: str = "/lidar/points", imu_topic: str | None = "/imu/data",
             fov_top_deg: float = 10.0, max_frame_offset_s: float = 0.06,
             seg_cfg: SegmentationConfig | None = None, surf_cfg: SurfaceConfig | None = None,
             progress=None, city_model_nlos: bool = False, imu=None) -> PerceptionResult:
    """Run the perception front end over a data set.

    Parameters
    ----------
    co : rover code observables (the records decisions are made for)
    pose_t_s, R_enu_body, t_enu_body_m : (n,), (n, 3, 3), (n, 3) body poses at GNSS epochs (from a
        first, uncorrected estimate); the attitude is replaced by the IMU orientation when the
        bag has one
    footprints : city model in ENU for the height extension (may be empty)
    cn0_deficit_db : geometric NLOS flags are confirmed by a C/N0 this far below the receiver's
        LOS level at that elevation (None: geometry only)
    imu : the bag's :class:`~pgnss_graph.datasets.rosbag_source.ImuSeries` when the caller has
        read it already (else read from ``imu_topic``)
    city_model_nlos : also use ``footprints`` where the LiDAR cannot see: a signal whose line of
        sight the model blocks is a geometric NLOS candidate even without a detected wall
        (buildings beyond the LiDAR's range or hidden behind others), and an NLOS signal
        without a LiDAR reflector is corrected by the model's shortest reflection whose two
        legs are free in the model. LiDAR decisions stay first: a LiDAR correction is kept.
    """
    cfg = nlos_cfg or NlosConfig()
    fe = PerceptionFrontEnd(HeightSource(list(footprints), default_height_m=default_height_m),
                            R_body_lidar, t_body_lidar_m, fov_top_deg=fov_top_deg, nlos=cfg,
                            seg=seg_cfg or SegmentationConfig(), surf=surf_cfg or SurfaceConfig())
    city = None
    if city_model_nlos and footprints:
        from ..citymodel.mesh import extrude
        from ..citymodel.visibility import CityVisibility

        vis = CityVisibility(list(footprints))
        city = (vis, extrude(list(footprints))[1])
    n = co.pr_m.size
    action = np.full(n, LOS, dtype="<U12")
    nlos = np.zeros(n, bool)
    excess = np.zeros(n)
    var = np.zeros(n)
    evaluated = np.zeros(n, bool)
    tags = gps_seconds(co.epoch_week, co.epoch_tow_s)
    if imu is None and imu_topic:
        imu = read_imu_or_none(bag, imu_topic)
    att = _imu_attitude(imu, pose_t_s) if imu is not None else None
    # C/N0 LOS envelope from the receiver's own data at the first-pass positions.
    env = None
    if cn0_deficit_db is not None:
        ant0 = frame.to_ecef(t_enu_body_m + np.einsum("nij,j->ni", R_enu_body, lever_arm_m))
        # nearest pose: a tag a few ms after its pose time must not take the next epoch's pose
        tg = tags[co.epoch]
        if len(pose_t_s) > 1:
            j = np.clip(np.searchsorted(pose_t_s, tg), 1, len(pose_t_s) - 1)
            k = np.where(np.abs(pose_t_s[j - 1] - tg) <= np.abs(pose_t_s[j] - tg), j - 1, j)
        else:
            k = np.zeros(tg.size, int)
        _, el_all = azimuth_elevation(ant0[k], np.where(np.isfinite(co.sat_pos_ecef_m), co.sat_pos_ecef_m, 1e7))
        ok = co.usable & np.isfinite(co.cn0_dbhz)
        env = Cn0Envelope.fit(el_all[ok], co.cn0_dbhz[ok])
    result = PerceptionResult(action, nlos, excess, var, evaluated)
    t0 = time.perf_counter()
    e = 0
    starts = np.searchsorted(co.epoch, np.arange(co.n_epochs + 1))
    for fr in iter_frames(bag, lidar_topic):
        if e >= co.n_epochs:
            break
        ts = unix_ns_to_gps(fr.stamp_ns)
        while e < co.n_epochs and ts - tags[e] > max_frame_offset_s:
            result.frames_skipped.append(f"epoch {e}: no LiDAR frame within {max_frame_offset_s:.2f} s")
            e += 1
        if e >= co.n_epochs or tags[e] - ts > max_frame_offset_s:
            continue
        j = int(np.argmin(np.abs(pose_t_s - tags[e])))
        R = att[j] if att is not None and np.isfinite(att[j]).all() else R_enu_body[j]
        t = t_enu_body_m[j]
        fe.update(fr.points, ts, R, t)
        result.frames_used += 1
        recs = np.arange(starts[e], starts[e + 1])
        recs = recs[co.usable[recs]]
        ant_enu = t + R @ lever_arm_m
        ant = frame.to_ecef(ant_enu)
        az, el = azimuth_elevation(ant, co.sat_pos_ecef_m[recs])
        s = (co.sat_pos_ecef_m[recs] - ant) @ frame.R_enu_ecef.T
        s /= np.linalg.norm(s, axis=1, keepdims=True)
        dec = fe.decide(ts, ant_enu, s, az, el)
        if city is not None:
            dec = _with_city_model(dec, city, ant_enu, s, cfg)
        flag = dec.nlos.copy()
        if env is not None:
            weak = env.deficit_db(el, co.cn0_dbhz[recs]) > cn0_deficit_db
            flag &= weak
        act = np.where(flag, dec.action, LOS)
        action[recs] = act
        nlos[recs] = flag
        excess[recs] = np.where(flag, dec.excess_m, 0.0)
        var[recs] = np.where(flag, dec.extra_var_m2, 0.0)
        evaluated[recs] = el >= np.deg2rad(elev_mask_deg)
        result.views[e] = EpochView(float(tags[e]), dec.edges, co.sat[recs], az, el, act)
        if progress is not None:
            progress(e / co.n_epochs)
        e += 1
    result.frames_skipped += fe.skipped
    result.seconds_per_frame = (time.perf_counter() - t0) / max(result.frames_used, 1)
    return result


def _with_city_model(dec, city, ant_enu: np.ndarray, s: np.ndarray, cfg: NlosConfig):
    """LiDAR decision completed by the city model (see ``perceive``'s ``city_model_nlos``)."""
    import dataclasses

    from ..citymodel.reflection import shortest_free_reflection

    vis, walls = city
    blocked = vis.blocked(ant_enu, s)
    nlos = dec.nlos | blocked
    need = nlos & (dec.action != CORRECTED)
    if not np.any(need):
        return dataclasses.replace(dec, nlos=nlos)
    action, exc, var = dec.action.copy(), dec.excess_m.copy(), dec.extra_var_m2.copy()
    e = shortest_free_reflection(ant_enu, s[need], walls, cfg.max_reflection_distance_m,
                                 lambda o, d, t_far: ~vis.scene.blocked(o, d, t_far))
    idx = np.nonzero(need)[0]
    has = np.isfinite(e)
    action[idx[has]], exc[idx[has]], var[idx[has]] = CORRECTED, e[has], cfg.correction_sigma_m ** 2
    rest = idx[~has]
    if cfg.no_reflector == NoReflector.EXCLUDE:
        action[rest], var[rest] = EXCLUDED, np.inf
    else:
        action[rest], var[rest] = DOWNWEIGHTED, cfg.downweight_sigma_m ** 2
    exc[rest] = 0.0
    return dataclasses.replace(dec, nlos=nlos, action=action, excess_m=exc, extra_var_m2=var)


def read_imu_or_none(bag: Path, topic: str):
    """The bag's IMU series, or None (logged) when it has none: attitude then comes from the
    pose estimate, motion from the motion model."""
    try:
        return read_imu(bag, topic)
    except Exception as exc:  # no IMU topic, or not a bag (a KITTI/PCD folder)
        log.info("no IMU in %s (%s)", bag, exc)
        return None


def _imu_attitude(imu, t_s: np.ndarray) -> np.ndarray | None:
    """IMU orientation (ENU <- body) at the pose times, or None when the series has none."""
    from scipy.spatial.transform import Rotation

    ok = np.isfinite(imu.quat_xyzw).all(axis=1)
    if ok.sum() < 2:
        return None
    ti = np.array([unix_ns_to_gps(int(s)) for s in imu.stamp_ns[ok]])
    j = np.clip(np.searchsorted(ti, t_s), 0, ti.size - 1)
    return Rotation.from_quat(imu.quat_xyzw[ok][j]).as_matrix()


__all__ = ["perceive", "PerceptionResult", "EpochView", "NoReflector"]
