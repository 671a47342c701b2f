"""Scan-to-model matching of an epoch's scan from a pose guess: an absolute position prior.

The epoch's deskewed scan (``navigation.lidar.LidarEpoch``) is registered against the city model
(``citymodel.scan_matching``: point-to-plane ICP, gated) from the predicted pose; the covariance
comes from the scan's surface and edge features (Shetty & Gao eqs. 2-14) through the calibrated
model. When no match was accepted for a while (start-up, or lost), ICP also starts from a grid of
horizontal offsets around the prediction and the best gated match is kept (Shetty & Gao, Fig. 5).
"""

from __future__ import annotations

import dataclasses

import time
from dataclasses import dataclass

import gtsam
import numpy as np

from ..citymodel.calibration import MatchCovarianceModel
from ..citymodel.footprints import Footprint
from ..citymodel.scan_matching import MatchSettings, ModelCloud, match_scan
from ..lidar.features import FeatureSettings
from .lidar import LidarEpoch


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
    seconds: float = float("nan")


class CityModelMatcher:
    """Scan-to-model ICP of an epoch's scan from a pose guess, gated, with the calibrated
    feature covariance. The matched LiDAR pose belongs to the frame's reference time and is moved
    to the epoch time along the odometry before it becomes a body-position prior."""

    def __init__(self, footprints: list[Footprint], T_body_lidar: np.ndarray,
                 matching: MatchSettings | None = None, covariance: MatchCovarianceModel | None = None,
                 feature_settings: FeatureSettings | None = None) -> None:
        self.model = ModelCloud(footprints, matching)
        self.T_body_lidar = np.asarray(T_body_lidar, float)
        self.cov_model = covariance or MatchCovarianceModel()
        self.feat_settings = feature_settings or FeatureSettings()

    def match(self, k: int, le: LidarEpoch, d_ep_fr: np.ndarray, T_enu_body_guess: gtsam.Pose3,
              search_m: float = 0.0) -> PriorMatch | None:
        """Match at epoch k. ``d_ep_fr``: (4, 4) LiDAR motion from the epoch to the frame time.
        ``search_m`` > 0 (no recent prior: start-up, or lost) also starts ICP from a grid of
        horizontal offsets within that radius (Shetty & Gao, Fig. 5), screened by the coarsest
        level alone; the ``search_keep`` starts fitting best there run in full, and the gated
        match with the highest fitness is kept; the jump gate grows by the radius."""
        if le is None or le.scan_m is None:
            return None
        t_start = time.perf_counter()
        G = T_enu_body_guess.matrix() @ self.T_body_lidar @ d_ep_fr
        s = self.model.s
        offsets = [np.zeros(2)]
        if search_m > 0:
            step = max(s.search_step_m, 1.0)
            g = step * np.arange(-np.floor(search_m / step), np.floor(search_m / step) + 1)  # centred on 0
            offsets += [np.array([a, b]) for a in g for b in g if 0 < np.hypot(a, b) <= search_m + 1e-9]
            if len(offsets) > s.search_keep:
                coarse = []
                for off in offsets:
                    G_try = G.copy()
                    G_try[:2, 3] += off
                    coarse.append(match_scan(self.model, le.scan_m, G_try, None, None,
                                             levels=s.max_correspondence_m[:1]).fitness)
                offsets = [offsets[i] for i in np.argsort(coarse)[::-1][: s.search_keep]]
        best = None
        for off in offsets:
            G_try = G.copy()
            G_try[:2, 3] += off
            m = match_scan(self.model, le.scan_m, G_try, le.features, self.feat_settings)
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
        return PriorMatch(k, ok, reason, T_map_body[:3, 3].copy(), cov, m.info_map,
                          np.asarray(T_enu_body_guess.translation()), m.fitness, m.rmse_m, m.jump_m,
                          m.n_features, time.perf_counter() - t_start)


def free_degenerate_directions(pm: PriorMatch, information_6x6: np.ndarray | None, R_enu_lidar: np.ndarray,
                               degenerate_below: float, free_sigma_m: float = 30.0) -> PriorMatch:
    """The match with its covariance opened along the directions its scan does not constrain.

    A scan-to-model match can fix only what the scan's planes face (``lidar.degeneracy``): in a
    corridor the match slides along the street, and its feature covariance does not say so (on
    the degenerate corridor scenario the accepted matches were 32 m off with a 1.1 m sigma).
    ``information_6x6`` is the frame's registration information (LiDAR frame); its translation
    directions below ``degenerate_below`` of the strongest get ``free_sigma_m`` (ENU) added.
    """
    if pm is None or not pm.ok or information_6x6 is None or not np.isfinite(information_6x6).all():
        return pm
    from ..lidar.degeneracy import translation_information

    w, V = np.linalg.eigh(translation_information(np.asarray(information_6x6, float)))
    weak = V[:, w < degenerate_below * max(float(w.max()), 1e-12)]
    if weak.shape[1] == 0:
        return pm
    U = np.asarray(R_enu_lidar, float) @ weak
    cov = pm.cov_enu_m2 + free_sigma_m ** 2 * U @ U.T
    return dataclasses.replace(pm, cov_enu_m2=0.5 * (cov + cov.T),
                               reason=(pm.reason + "; " if pm.reason else "") + f"{weak.shape[1]} direction(s) free "
                               "(degenerate scan)")


def freed_match(pm: PriorMatch | None, lidar, le: LidarEpoch, T_enu_body: gtsam.Pose3, T_body_lidar: np.ndarray,
                degenerate_below: float) -> PriorMatch | None:
    """:func:`free_degenerate_directions` with the information of the frame ``le`` came from
    (``lidar.information_at``; a LiDAR source without registrations has none: unchanged)."""
    if pm is None or not pm.ok:
        return pm
    info = getattr(lidar, "information_at", None)
    R = T_enu_body.rotation().matrix() @ np.asarray(T_body_lidar, float)[:3, :3]
    return free_degenerate_directions(pm, info(le.t_ref_s) if info else None, R, degenerate_below)


__all__ = ["free_degenerate_directions", "freed_match", "PriorMatch", "CityModelMatcher"]
