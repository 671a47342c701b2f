"""Scan-to-model matching of an epoch's scan from a pose guess: an absolute position prior.

The epoch's deskewed scan (``navigation.lidar.LidarEpoch``) is registered against the city model
(``citymodel.scan_matching``: point-to-plane ICP, gated) from the predicted pose; the covariance
comes from the scan's surface and edge features (Shetty & Gao eqs. 2-14) through the calibrated
model. When no match was accepted for a while (start-up, or lost), ICP also starts from a grid of
horizontal offsets around the prediction and the best gated match is kept (Shetty & Gao, Fig. 5).

Along a direction the scan does not constrain (``lidar.degeneracy``: a corridor's axis) ICP's
answer is arbitrary: its normal equations are singular there, and the same scan from the same
guess slid between -989 m and +663 m in five calls on the degenerate corridor (rounding decides
where a singular system goes). Such directions are remapped to the guess before the gates
(solution remapping, Zhang et al. 2016) and carry no information (:func:`scan_free_directions`,
:func:`free_degenerate_directions`).

The stated covariance adds the map's own orientation error (:class:`FootprintOrientation`): the
calibrated floor is a per-match error of the size of the footprints' offsets, but a footprint
turned by an angle moves each of its walls by that angle times the wall's distance from the
footprint's centre, the same at every epoch beside it. And because a footprint's error is the
same at every epoch, the matches that see the same footprints are not independent: n earlier
matches of them within the smoother's window (share-weighted) inflate the map's part of a new
match's covariance by 1 + n, so that a street of matches against one wrongly mapped building
weighs about what one match does against the GNSS, not n times that.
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
from ..gnss.consistency import redundancy, snapshot_consistency
from ..gnss.epochs import GnssEpoch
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
    wall_fitness: float = float("nan")


class FootprintOrientation:
    """Where a match beside the city model's walls goes when their footprints are turned.

    A footprint turned by theta about its centre moves a wall point by theta times its distance
    along the wall from the centre's foot, across the wall. A match fits the walls within
    ``radius_m`` that face it, each about as much as its length there (w), along its outward
    normal n: the match moves by A^+ sum_i w_i n_i d_i with A = sum_i w_i n_i n_i^T. With
    independent angles of standard deviation sigma per footprint f, its covariance is
    sigma^2 A^+ (sum_f g_f g_f^T) A^+, g_f = sum over f's walls of w_i n_i s_i (s_i: the lever of
    the wall's seen part). Beside a corridor's long block the levers are hundreds of metres;
    beside the built-in canyon's blocks, tens.
    """

    def __init__(self, footprints: list[Footprint]) -> None:
        p0, p1, c, f = [], [], [], []
        for i, fp in enumerate(footprints):
            xy = np.asarray(fp.xy_m, float)
            c.append(np.repeat(polygon_centroid(xy)[None], len(xy), axis=0))
            p0.append(xy)
            p1.append(np.roll(xy, -1, axis=0))
            f.append(np.full(len(xy), i))
        self.p0 = np.vstack(p0) if p0 else np.zeros((0, 2))
        d = (np.vstack(p1) if p1 else np.zeros((0, 2))) - self.p0
        self.length = np.linalg.norm(d, axis=1)
        ok = self.length > 1e-6
        self.p0, self.length = self.p0[ok], self.length[ok]
        self.t = d[ok] / self.length[:, None]
        self.n = np.column_stack([self.t[:, 1], -self.t[:, 0]])  # outward for counter-clockwise rings
        self.centre = np.vstack(c)[ok] if c else np.zeros((0, 2))
        self.footprint = np.concatenate(f)[ok] if f else np.zeros(0, int)

    def _seen(self, xy: np.ndarray, radius_m: float):
        """The walls a match at ``xy`` fits: (indices, their length within ``radius_m``, the
        middle of that part), facing it."""
        q = np.asarray(xy, float)[:2]
        u = np.clip(np.einsum("ij,ij->i", q - self.p0, self.t), 0.0, self.length)
        foot = self.p0 + u[:, None] * self.t
        dist = np.linalg.norm(q - foot, axis=1)
        facing = np.einsum("ij,ij->i", q - foot, self.n) > 0
        half = np.sqrt(np.maximum(radius_m ** 2 - dist ** 2, 0.0))
        lo, hi = np.maximum(0.0, u - half), np.minimum(self.length, u + half)
        use = np.flatnonzero(facing & (dist <= radius_m) & (hi > lo))
        mid = self.p0[use] + (0.5 * (lo[use] + hi[use]))[:, None] * self.t[use]
        return use, (hi - lo)[use], mid

    def shares(self, xy: np.ndarray, radius_m: float) -> dict[int, float]:
        """Footprint index -> its share of the walls a match at ``xy`` fits (sum 1; empty: none)."""
        use, w, _ = self._seen(xy, radius_m)
        out: dict[int, float] = {}
        for f, x in zip(self.footprint[use], w):
            out[int(f)] = out.get(int(f), 0.0) + float(x)
        tot = sum(out.values())
        return {f: x / tot for f, x in out.items()} if tot > 0 else {}

    def covariance(self, xy: np.ndarray, radius_m: float, sigma_rad: float) -> np.ndarray:
        """(3, 3) ENU covariance (horizontal block) of a match at ``xy`` from the footprints'
        orientation errors of ``sigma_rad``."""
        out = np.zeros((3, 3))
        if sigma_rad <= 0 or len(self.p0) == 0:
            return out
        use, w, mid = self._seen(xy, radius_m)
        if use.size == 0:
            return out
        lever = np.einsum("ij,ij->i", mid - self.centre[use], self.t[use])
        n = self.n[use]
        A = np.einsum("i,ij,ik->jk", w, n, n)
        G = np.zeros((2, 2))
        for fi in np.unique(self.footprint[use]):
            m = self.footprint[use] == fi
            g = np.einsum("i,ij->j", w[m] * lever[m], n[m])
            G += np.outer(g, g)
        Ap = np.linalg.pinv(A, rcond=1e-6)
        out[:2, :2] = sigma_rad ** 2 * Ap @ G @ Ap
        return 0.5 * (out + out.T)


def polygon_centroid(xy: np.ndarray) -> np.ndarray:
    """(2,) area centroid of a simple polygon (n, 2) (the vertex mean when it has no area)."""
    x, y = np.asarray(xy, float).T
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    a = 0.5 * cross.sum()
    if abs(a) < 1e-9:
        return np.asarray(xy, float).mean(axis=0)
    return np.array([((x + x1) * cross).sum(), ((y + y1) * cross).sum()]) / (6.0 * a)


class CityModelMatcher:
    """Scan-to-model ICP of an epoch's scan from a pose guess, gated, with the calibrated
    feature covariance and the map's orientation error (:class:`FootprintOrientation`), the
    map's part inflated by the matches of the same footprints within ``window_s`` (None: each
    match on its own). The matched LiDAR pose belongs to the frame's reference time and is moved
    to the epoch time along the odometry before it becomes a body-position prior."""

    def __init__(self, footprints: list[Footprint], T_body_lidar: np.ndarray,
                 matching: MatchSettings | None = None, covariance: MatchCovarianceModel | None = None,
                 feature_settings: FeatureSettings | None = None, window_s: float | None = None) -> None:
        self.model = ModelCloud(footprints, matching)
        self.T_body_lidar = np.asarray(T_body_lidar, float)
        self.cov_model = covariance or MatchCovarianceModel()
        self.feat_settings = feature_settings or FeatureSettings()
        self.orientation = FootprintOrientation(list(footprints))
        self.window_s = window_s
        self._recent: list[tuple[float, dict[int, float]]] = []  # accepted matches: (frame time, shares)

    def shared(self, t_s: float, shares: dict[int, float]) -> float:
        """Earlier accepted matches within the window that saw the footprints of ``shares``
        (each weighted by the overlap of the two matches' shares: 1 for the same walls)."""
        if self.window_s is None:
            return 0.0
        if self._recent and t_s < self._recent[-1][0]:
            self._recent = []  # a new pass over the data (the batch's re-matching)
        self._recent = [(t, sh) for t, sh in self._recent if t_s - t <= self.window_s]
        return float(sum(sum(min(x, sh.get(f, 0.0)) for f, x in shares.items()) for t, sh in self._recent if t < t_s))

    def match(self, k: int, le: LidarEpoch, d_ep_fr: np.ndarray, T_enu_body_guess: gtsam.Pose3,
              search_m: float = 0.0, free_enu: np.ndarray | None = None) -> PriorMatch | None:
        """Match at epoch k. ``d_ep_fr``: (4, 4) LiDAR motion from the epoch to the frame time.
        ``search_m`` > 0 (no recent prior: start-up, or lost) also starts ICP from a grid of
        horizontal offsets within that radius (Shetty & Gao, Fig. 5), screened by the coarsest
        level alone; the ``search_keep`` starts fitting the walls best there run in full, and the
        gated match with the highest wall fitness is kept; the jump gate grows by the radius.
        ``free_enu``: (3, f) ENU directions the scan does not constrain (:func:`scan_free_directions`):
        the match keeps the guess along them, before its jump is gated."""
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
                                             levels=s.max_correspondence_m[:1]).wall_fitness)
                offsets = [offsets[i] for i in np.argsort(coarse)[::-1][: s.search_keep]]
        U = None if free_enu is None or np.asarray(free_enu).shape[1] == 0 else np.asarray(free_enu, float)
        best = None
        for off in offsets:
            G_try = G.copy()
            G_try[:2, 3] += off
            m = match_scan(self.model, le.scan_m, G_try, le.features, self.feat_settings)
            if U is not None and np.isfinite(m.T_map_lidar).all():
                d = m.T_map_lidar[:3, 3] - G[:3, 3]
                m.T_map_lidar = m.T_map_lidar.copy()
                m.T_map_lidar[:3, 3] -= U @ (U.T @ d)
                jump = float(np.linalg.norm(m.T_map_lidar[:2, 3] - G_try[:2, 3]))
                if not m.ok and m.reason.startswith("jump") and jump <= s.max_jump_m:
                    m.ok, m.reason = True, ""  # the jump was a slide along a free direction
            m.jump_m = float(np.linalg.norm(m.T_map_lidar[:2, 3] - G[:2, 3]))
            if search_m > 0 and not m.ok and m.reason.startswith("jump") and m.jump_m <= s.max_jump_m + search_m:
                m.ok, m.reason = True, ""
            # ranked by the walls: the ground fits at any horizontal offset
            if best is None or (m.ok, m.wall_fitness) > (best.ok, best.wall_fitness):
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
        if ok:
            cm = self.cov_model
            xy = m.T_map_lidar[:2, 3]
            floor = np.diag([cm.floor_h_m ** 2, cm.floor_h_m ** 2, cm.floor_v_m ** 2])
            mapped = floor + self.orientation.covariance(xy, s.radius_m, np.radians(cm.rotation_sigma_deg))
            shares = self.orientation.shares(xy, s.radius_m)
            cov = cov - floor + (1.0 + self.shared(le.t_ref_s, shares)) * mapped
            if self.window_s is not None:
                self._recent.append((le.t_ref_s, shares))
        return PriorMatch(k, ok, reason, T_map_body[:3, 3].copy(), cov, m.info_map,
                          np.asarray(T_enu_body_guess.translation()), m.fitness, m.rmse_m, m.jump_m,
                          m.n_features, time.perf_counter() - t_start, m.wall_fitness)


def search_radius_m(lost: bool, sigma_h_m: float, search_sigma_m: float, min_search_m: float,
                    max_search_m: float) -> float | None:
    """Radius (m) of a city-model search, 0 for a plain match (not lost), None for no match.

    A lost navigator searches 2.5 ``search_sigma_m`` (its prediction's, or a shadow fix's),
    clipped to [``min_search_m``, ``max_search_m``]. But the search must reach where the
    receiver may be: 2.5 sigma of the navigator's own prediction (``sigma_h_m``). When that is
    wider than ``max_search_m``, a match found within the radius is as likely the next block's
    canyon as the right one (a street grid repeats), so none is tried. A shadow fix's spread
    cannot stand in for the prediction's: it is the spread within its own candidates' disk
    (``family_supertall``: a shadow fix 76 m off stated 6 m, the search locked one block over,
    and every later match followed it, 78 m off for the whole drive).
    """
    if not lost:
        return 0.0
    if 2.5 * sigma_h_m > max_search_m + 1e-9:
        return None
    return float(np.clip(2.5 * search_sigma_m, min_search_m, max_search_m))


def search_vouched(used: GnssEpoch, min_redundancy: int = 1, probability: float | None = None) -> bool:
    """May a city-model search start from this epoch (``NavigatorOptions.search_min_redundancy``)?

    ``used``: the epoch's signals after the NLOS decisions. They must have ``min_redundancy``
    measurements beyond the unknowns (3 + one clock per constellation) and, with ``probability``,
    pass the chi-square test at their own fix (``gnss.consistency``). Without a redundant signal
    there are no residuals, so nothing has checked the sigma the search's reach is judged by.
    """
    if min_redundancy > 0 and redundancy(used) < min_redundancy:
        return False
    return probability is None or snapshot_consistency(used, probability, max(min_redundancy, 1))[0]


def scan_free_directions(constraint, R_enu_lidar: np.ndarray, degenerate_below: float,
                         min_support: float = 0.0) -> np.ndarray | None:
    """(3, f) ENU directions a scan does not constrain (``lidar.degeneracy``), or None.

    ``constraint``: the frame's ``RegistrationConstraint`` (or its (6, 6) information alone,
    then without the support test); ``R_enu_lidar``: the LiDAR's attitude."""
    from ..lidar.degeneracy import RegistrationConstraint

    if constraint is None:
        return None
    if not isinstance(constraint, RegistrationConstraint):
        constraint = RegistrationConstraint(np.asarray(constraint, float), -1)
    if not np.isfinite(constraint.information_6x6).all():
        return None
    weak = constraint.weak_directions(degenerate_below, min_support)
    return np.asarray(R_enu_lidar, float) @ weak if weak.shape[1] else None


def free_degenerate_directions(pm: PriorMatch | None, free_enu: np.ndarray | None,
                               free_sigma_m: float = 100.0) -> PriorMatch | None:
    """The match with no information along the directions its scan does not constrain.

    A scan-to-model match can fix only what the scan's planes face (``lidar.degeneracy``): in a
    corridor the match slides along the street, and its feature covariance does not say so (on
    the degenerate corridor scenario the accepted matches were 32 m off with a 1.1 m sigma).
    ``free_enu``: (3, f) ENU directions (:func:`scan_free_directions`); the matched position
    keeps the guess along them (as :meth:`CityModelMatcher.match` does) and gets
    ``free_sigma_m`` there.
    """
    if pm is None or not pm.ok or free_enu is None or np.asarray(free_enu).shape[1] == 0:
        return pm
    U = np.asarray(free_enu, float)
    p = pm.p_body_enu_m - U @ (U.T @ (pm.p_body_enu_m - pm.guess_enu_m))
    cov = pm.cov_enu_m2 + free_sigma_m ** 2 * U @ U.T
    return dataclasses.replace(pm, p_body_enu_m=p, cov_enu_m2=0.5 * (cov + cov.T),
                               reason=(pm.reason + "; " if pm.reason else "") + f"{U.shape[1]} direction(s) free "
                               "(degenerate scan)")


def match_free_directions(lidar, le: LidarEpoch, T_enu_body: gtsam.Pose3, T_body_lidar: np.ndarray,
                          odometry_settings) -> np.ndarray | None:
    """:func:`scan_free_directions` of the frame ``le`` came from (``lidar.constraint_at``; a
    LiDAR source without registrations has none: None), with the odometry's rule
    (``OdometrySettings.degenerate_below`` and ``min_support``)."""
    at = getattr(lidar, "constraint_at", None)
    if at is None or le is None:
        return None
    R = T_enu_body.rotation().matrix() @ np.asarray(T_body_lidar, float)[:3, :3]
    return scan_free_directions(at(le.t_ref_s), R, odometry_settings.degenerate_below,
                                odometry_settings.min_support)


def freed_match(matcher: CityModelMatcher, k: int, lidar, le: LidarEpoch, d_ep_fr: np.ndarray,
                T_enu_body_guess: gtsam.Pose3, T_body_lidar: np.ndarray, odometry_settings,
                search_m: float = 0.0) -> PriorMatch | None:
    """The match of epoch ``k`` (:meth:`CityModelMatcher.match`) kept to the guess along the
    directions its scan does not constrain and free there (the graph navigator, the UKF and the
    batch's re-matching alike)."""
    free = match_free_directions(lidar, le, T_enu_body_guess, T_body_lidar, odometry_settings)
    pm = matcher.match(k, le, d_ep_fr, T_enu_body_guess, search_m, free_enu=free)
    return free_degenerate_directions(pm, free, odometry_settings.free_sigma_m)


__all__ = ["scan_free_directions", "free_degenerate_directions", "match_free_directions", "freed_match",
           "FootprintOrientation", "polygon_centroid", "PriorMatch", "CityModelMatcher", "search_radius_m",
           "search_vouched"]
