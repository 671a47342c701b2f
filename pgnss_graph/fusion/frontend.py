"""The LiDAR/city-model front end of the fusion methods: odometry factors, city-model pose
priors and ray-cast NLOS gating, per GNSS epoch.

One object serves both the batch and the streaming estimator: it is built once from the KISS-ICP
pass over the data (relative poses, and the deskewed frame nearest to each GNSS epoch with its
features), and answers per-epoch questions given a pose guess:

- ``odometry_factor(k)``: the relative pose from epoch k-1 to k (``BetweenFactorPose3``);
- ``match(k, T_enu_body)``: scan-to-model ICP from that guess, gated, with the calibrated
  feature covariance; the matched LiDAR pose belongs to the frame's mid-sweep time, and is moved
  to the epoch time along the odometry before it becomes a body-position prior;
- ``blocked(ep, antenna_ecef)``: which satellites the city model hides from the antenna.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import gtsam
import numpy as np

from ..citymodel.calibration import MatchCovarianceModel
from ..citymodel.footprints import Footprint
from ..citymodel.scan_matching import MatchSettings, ModelCloud, match_scan
from ..citymodel.visibility import CityVisibility
from ..factors import keys as K
from ..factors.lidar_odometry import lidar_odometry_factor
from ..factors.pose_prior import position_prior_factor
from ..factors.robust import robustify
from ..frames import EnuFrame
from ..gnss.epochs import GnssEpoch
from ..lidar.features import FeatureSettings, Features, extract_features
from ..lidar.odometry import FramePoses, OdometrySettings, RelativePose, relative_poses

log = logging.getLogger("pgnss_graph.fusion")


@dataclass
class PriorMatch:
    """A city-model match at one epoch.

    Attributes
    ----------
    k : epoch index;  ok : passed the gates;  reason : why not
    p_body_enu_m : (3,) matched body position at the epoch time, ENU metres
    cov_enu_m2 : (3, 3) calibrated covariance, ENU
    info_map : (3, 3) raw feature information (for calibration)
    guess_enu_m : (3,) body position the match started from
    fitness, rmse_m, jump_m, n_features : ICP quality
    """

    k: int
    ok: bool
    reason: str
    p_body_enu_m: np.ndarray
    cov_enu_m2: np.ndarray
    info_map: np.ndarray
    guess_enu_m: np.ndarray
    fitness: float
    rmse_m: float
    jump_m: float
    n_features: int


def _pose_matrix(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def prepare_scans(fp: FramePoses, feat_settings: FeatureSettings | None = None
                  ) -> tuple[dict[int, np.ndarray], dict[int, Features]]:
    """Features of the kept frames (full resolution, ring order) and the frames themselves on a
    0.3 m grid (ICP runs on a coarser one anyway; this bounds the memory)."""
    from .._open3d import open3d

    o3d = open3d()
    scans, feats = {}, {}
    for k, pts in fp.kept.items():
        p = np.asarray(pts, float)
        feats[k] = extract_features(p, fp.kept_ring.get(k), feat_settings)
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
        scans[k] = np.asarray(pc.voxel_down_sample(0.3).points, np.float32)
    return scans, feats


class LidarFrontEnd:
    """Odometry, city-model priors and NLOS gating for the GNSS epochs at ``epoch_t_s``."""

    def __init__(self, frame_poses: FramePoses, epoch_t_s: np.ndarray, R_body_lidar: np.ndarray,
                 t_body_lidar_m: np.ndarray, footprints: list[Footprint],
                 odometry: OdometrySettings | None = None, matching: MatchSettings | None = None,
                 feature_settings: FeatureSettings | None = None,
                 covariance: MatchCovarianceModel | None = None,
                 prior_kernel: tuple[str, float] = ("huber", 1.345), use_priors: bool = True,
                 scans: dict[int, np.ndarray] | None = None,
                 scan_features: dict[int, Features] | None = None) -> None:
        self.fp = frame_poses
        self.t_ep = np.asarray(epoch_t_s, float)
        self.T_body_lidar = _pose_matrix(np.asarray(R_body_lidar, float), np.asarray(t_body_lidar_m, float))
        self.odo_settings = odometry or OdometrySettings()
        self.rel: dict[int, RelativePose] = {r.k: r for r in relative_poses(
            frame_poses, self.t_ep, R_body_lidar, t_body_lidar_m, self.odo_settings)}
        self.cov_model = covariance or MatchCovarianceModel()
        self.feat_settings = feature_settings or FeatureSettings()
        self.prior_kernel = prior_kernel
        self.model = ModelCloud(footprints, matching) if (footprints and use_priors) else None
        self.visibility = CityVisibility(footprints) if footprints else None
        if scans is None or scan_features is None:
            scans, scan_features = prepare_scans(frame_poses, self.feat_settings)
        self.scans: dict[int, np.ndarray] = scans
        self.features: dict[int, Features] = scan_features
        self.matches: dict[int, PriorMatch] = {}
        self.match_seconds: list[float] = []  # wall time of each match() call (benchmarks, report)

    # -- odometry ---------------------------------------------------------------------------
    def odometry(self, k: int) -> RelativePose | None:
        return self.rel.get(k)

    def odometry_factor(self, k: int) -> gtsam.NonlinearFactor | None:
        r = self.rel.get(k)
        if r is None:
            return None
        return lidar_odometry_factor(K.X(r.k_prev), K.X(r.k), r.T_prev_curr, r.covariance_6x6)

    # -- city-model priors ------------------------------------------------------------------
    def match(self, k: int, T_enu_body_guess: gtsam.Pose3, search_m: float = 0.0) -> PriorMatch | None:
        """Scan-to-model match at epoch k from a body-pose guess; None when there is no scan.

        ``search_m`` > 0 (no recent prior: start-up, or lost) also starts ICP from a grid of
        horizontal offsets within that radius (Shetty & Gao, Fig. 5) and keeps the gated match
        with the highest fitness; the jump gate grows by the radius.
        """
        if self.model is None or k not in self.scans:
            return None
        t_start = time.perf_counter()
        t_fr = self.fp.kept_t_s[k]
        T_ep = self.fp.pose_at(float(self.t_ep[k]))
        T_fr = self.fp.pose_at(float(t_fr))
        if T_ep is None or T_fr is None:
            return None
        # odometry motion from the epoch to the frame's own time
        d_ep_fr = np.linalg.inv(T_ep) @ T_fr
        G = T_enu_body_guess.matrix() @ self.T_body_lidar @ d_ep_fr
        s = self.model.s
        offsets = [np.zeros(2)]
        if search_m > 0:
            step = max(search_m / 3.0, 1.0)
            g = np.arange(-search_m, search_m + 1e-9, step)
            offsets += [np.array([a, b]) for a in g for b in g if 0 < np.hypot(a, b) <= search_m + 1e-9]
        best = None
        for off in offsets:
            G_try = G.copy()
            G_try[:2, 3] += off
            m = match_scan(self.model, self.scans[k], G_try, self.features.get(k), self.feat_settings)
            m.jump_m = float(np.linalg.norm(m.T_map_lidar[:2, 3] - G[:2, 3]))
            if search_m > 0 and not m.ok and m.reason.startswith("jump") and m.jump_m <= s.max_jump_m + search_m:
                m.ok, m.reason = True, ""
            if best is None or (m.ok, m.fitness) > (best.ok, best.fitness):
                best = m
        m = best
        T_map_body = m.T_map_lidar @ np.linalg.inv(d_ep_fr) @ np.linalg.inv(self.T_body_lidar)
        cov = self.cov_model.covariance(m.info_map) if m.n_features else np.full((3, 3), np.inf)
        ok, reason = m.ok, m.reason
        if ok:
            sig_max = float(np.sqrt(np.max(np.linalg.eigvalsh(cov))))
            if sig_max > s.max_sigma_m:
                ok, reason = False, (f"features leave a direction unconstrained (sigma {sig_max:.1f} m "
                                     f"> {s.max_sigma_m} m)")
        pm = PriorMatch(k, ok, reason, T_map_body[:3, 3].copy(), cov, m.info_map,
                        np.asarray(T_enu_body_guess.translation()), m.fitness, m.rmse_m, m.jump_m,
                        m.n_features)
        self.matches[k] = pm
        self.match_seconds.append(time.perf_counter() - t_start)
        return pm

    def prior_factor(self, pm: PriorMatch) -> gtsam.NonlinearFactor:
        noise_kernel = robustify(gtsam.noiseModel.Gaussian.Covariance(pm.cov_enu_m2), *self.prior_kernel)
        f = position_prior_factor(K.X(pm.k), pm.p_body_enu_m, pm.cov_enu_m2)
        return f.cloneWithNewNoiseModel(noise_kernel)

    # -- NLOS by ray casting --------------------------------------------------------------------
    def blocked(self, ep: GnssEpoch, antenna_ecef_m: np.ndarray, frame: EnuFrame) -> np.ndarray:
        """(ep.n,) True for satellites whose line of sight from the antenna hits the city model."""
        if self.visibility is None or ep.n == 0:
            return np.zeros(ep.n, bool)
        return self.visibility.blocked_ecef(frame, antenna_ecef_m, ep.sat_pos_ecef_m)


__all__ = ["LidarFrontEnd", "PriorMatch"]


def save_scans(path, fp: FramePoses, scans: dict[int, np.ndarray], feats: dict[int, Features]) -> None:
    """Cache the odometry pass (poses, kept scans and their features) as one ``.npz``."""
    from pathlib import Path

    ks = sorted(scans)
    arrays = {"t_s": fp.t_s, "T": fp.T_odom_lidar, "keys": np.array(ks, int),
              "kept_t_s": np.array([fp.kept_t_s[k] for k in ks], float),
              "seconds_per_frame": np.array(fp.seconds_per_frame),
              "skipped": np.array(fp.skipped, dtype=str)}
    for k in ks:
        f = feats[k]
        arrays[f"scan{k}"] = scans[k]
        arrays[f"fp{k}"], arrays[f"fk{k}"], arrays[f"fa{k}"], arrays[f"fr{k}"] = f.points, f.kind, f.axis, f.range_m
    tmp = Path(str(path) + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)


def load_scans(path) -> tuple[FramePoses, dict[int, np.ndarray], dict[int, Features]]:
    z = np.load(path)
    ks = [int(k) for k in z["keys"]]
    fp = FramePoses(z["t_s"], z["T"], [str(x) for x in z["skipped"]], {}, {},
                    {k: float(t) for k, t in zip(ks, z["kept_t_s"])}, float(z["seconds_per_frame"]))
    scans = {k: z[f"scan{k}"] for k in ks}
    feats = {k: Features(z[f"fp{k}"], z[f"fk{k}"], z[f"fa{k}"], z[f"fr{k}"]) for k in ks}
    return fp, scans, feats
