"""The code that decides NLOS, per epoch, at the predicted pose: LiDAR walls, the city model, C/N0.

One decision path serves every estimator (the fixed-lag graph, the UKF, the snapshot ``wls_nc``
and, re-run at the smoothed poses, the batch):

1. **LiDAR walls** (Wen et al.): the walls of the epoch's frame, placed in ENU with the
   predicted pose, join the wall map; their top edges, raised to the building height, are cast
   into the skyplot from the predicted antenna; a satellite under a top edge is NLOS, corrected
   by the mirror-image excess of a wall facing it, else excluded (or down-weighted).
2. **City model**, decided robustly against where the receiver may be: each satellite's line of
   sight is cast from the predicted antenna and from candidate positions around it (rings at
   one and two horizontal standard deviations of the prediction, Gaussian-weighted); it is
   *model-blocked* only where the weighted share of blocked candidates reaches
   ``robust_share`` (and *model-clear* where it stays below 1 - ``robust_share``). Where
   ``complete_with_city_model``, a model-blocked signal is an NLOS candidate even without a
   LiDAR wall, and an NLOS signal without a LiDAR reflector takes the model's shortest
   reflection whose two legs are free, its variance inflated by what the position uncertainty
   does to the excess path (2 sigma_h cos el). ``drop_model_blocked`` then removes
   model-blocked signals outright (Shetty & Gao's elimination; ``uncorrected``: those not
   corrected). With a prediction less certain than ``shadow_above_sigma_m`` (a start-up) the
   candidates are a grid over the whole uncertainty weighted by how well the epoch's signals
   fit each (:mod:`.shadow`, shadow matching), and the most likely candidate is returned as a
   better linearisation point. LiDAR walls need no such care: they are placed relative to the
   antenna, so a position error moves both together.
3. **C/N0 confirmation**: a geometric NLOS flag stands only when the signal is
   ``cn0_deficit_db`` below the receiver's LOS envelope, learnt online
   (:class:`~pgnss_graph.perception.cn0_model.OnlineCn0Envelope`) from the signals before it.
   Where there is no geometry at all yet (no confirmed LiDAR wall, the city model undecided: a
   start-up), a signal ``cn0_only_deficit_db`` below the envelope is down-weighted on its C/N0
   alone; a uniform deficit (an envelope off by a constant) down-weights every signal alike,
   which leaves the solution unchanged.

Everything comes from data at or before the epoch: the frame, the prediction, the envelope.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict

from ..citymodel.footprints import Footprint
from ..citymodel.mesh import extrude
from ..citymodel.reflection import shortest_free_reflection
from ..citymodel.visibility import CityVisibility
from ..frames import EnuFrame, azimuth_elevation
from ..gnss.epochs import GnssEpoch
from ..perception.cn0_model import Cn0Envelope, OnlineCn0Envelope
from ..perception.frontend import PerceptionFrontEnd
from ..perception.height import HeightSource
from ..perception.nlos import CORRECTED, DOWNWEIGHTED, EXCLUDED, LOS, NlosConfig, NoReflector
from ..perception.segmentation import SegmentationConfig
from ..perception.skyplot import TopEdges
from ..perception.surfaces import SurfaceConfig

#: action of a signal removed because the city model blocks its line of sight
MODEL_BLOCKED = "model_blocked"


@dataclass
class EpochDecisions:
    """Per satellite of one epoch (arrays over ``epoch.n``).

    Attributes
    ----------
    sat : (n,) ids;  rec_index : (n,) record numbers in the stream
    az_rad, el_rad : (n,) seen from the predicted antenna
    action : (n,) 'los', 'corrected', 'excluded', 'downweighted', 'model_blocked'
    excess_m : (n,) excess path subtracted from the pseudorange (0 unless corrected)
    extra_var_m2 : (n,) variance added to the pseudorange's (inf: not used)
    geometric_nlos : (n,) under a top edge or blocked by the model (before the C/N0 check)
    lidar_nlos : (n,) under a LiDAR top edge;  model_blocked : (n,) the model blocks the LOS
    nlos : (n,) the decision: NLOS (geometric and, where configured, confirmed by C/N0)
    cn0_deficit_db : (n,) below the LOS envelope
    edges : the LiDAR top edges the decision used (skyplots)
    shadow : the shadow-matching posterior when the prediction was too uncertain (else None)
    blocked_share : (n,) share of candidate positions from which the model blocks each line of
        sight (None without a city model);  antenna_enu_m : (3,) where the model was cast from
    """

    sat: np.ndarray
    rec_index: np.ndarray
    az_rad: np.ndarray
    el_rad: np.ndarray
    action: np.ndarray
    excess_m: np.ndarray
    extra_var_m2: np.ndarray
    geometric_nlos: np.ndarray
    lidar_nlos: np.ndarray
    model_blocked: np.ndarray
    nlos: np.ndarray
    cn0_deficit_db: np.ndarray
    edges: TopEdges | None = None
    shadow: object | None = None
    blocked_share: np.ndarray | None = None
    antenna_enu_m: np.ndarray | None = None

    @classmethod
    def none(cls, ep: GnssEpoch) -> "EpochDecisions":
        n = ep.n
        z = np.zeros(n, bool)
        return cls(ep.sat, ep.rec_index, ep.az_rad, ep.el_rad, np.full(n, LOS, dtype="<U13"), np.zeros(n),
                   np.zeros(n), z, z.copy(), z.copy(), z.copy(), np.zeros(n))

    def apply(self, ep: GnssEpoch) -> GnssEpoch:
        """The epoch with these corrections (pr - excess, variance + extra, inf dropped)."""
        from ..gnss.epochs import correct_epoch

        return correct_epoch(ep, self.excess_m, self.extra_var_m2)


class NlosSettings(BaseModel):
    """How the decision is made (built from the run configuration's ``perception`` and ``fusion``
    by ``NavigatorSettings.nlos_settings``)."""

    model_config = ConfigDict(extra="forbid")
    lidar: bool = True
    city_model: bool = True  # False: the city model decides nothing (heights for the LiDAR only)
    complete_with_city_model: bool = True
    use_city_model_heights: bool = True
    drop_model_blocked: str = "none"  # none | uncorrected | all
    cn0_deficit_db: float | None = 3.0
    default_height_m: float = 40.0
    unmapped_observed: bool = True  # PerceptionSettings.unmapped_wall_height == 'observed'
    fov_top_deg: float = 10.0
    nlos: NlosConfig = NlosConfig()
    segmentation: SegmentationConfig = SegmentationConfig()
    surfaces: SurfaceConfig = SurfaceConfig()
    robust_share: float = 0.8
    # dropping model-blocked signals never leaves fewer than min_kept: the strongest of those
    # the model blocks stay, with the correction or down-weighting decided for them (line of
    # sight where their C/N0 says so). From a wrong position (a start-up without a match) the
    # model blocks line-of-sight signals, and between tall walls it blocks nearly all: dropping
    # them all kept the 16-beam canyon's fusion 20-170 m off (GNSS alone converged in 16 s) and
    # left the plain corridor's fusion 3 of 15 signals (25 m off at its end). Measured on the
    # built-in canyon: fusion_fixed_lag 0.78 -> 0.81 m (restoring them as line of sight instead:
    # 1.39 m). 0 turns the floor off.
    min_kept: int = 6
    # geometry floor after the count floor (None: none): while the signals kept leave an HDOP
    # above max_hdop at the prediction, the least-blocked dropped signal (then the strongest)
    # comes back. Exclusion alone can leave only high satellites: on a real drive HDOP 1.2 ->
    # 2.8 and the fix worse (issue 13's oracle). restored_sigma_m: noise added to what either
    # floor brings back (None: none)
    max_hdop: float | None = None
    restored_sigma_m: float | None = None
    # a model-blocked signal is dropped only when its C/N0 confirms it (None: always): a deficit
    # more than drop_cn0_margin_db beyond the median deficit of the model-clear signals so far
    drop_cn0_margin_db: float | None = None
    unconfirmed_sigma_m: float | None = None  # noise added to the unconfirmed (None: kept as they are)
    shadow_above_sigma_m: float = 4.0
    cn0_only_deficit_db: float | None = 8.0
    cn0_only_where_clear: bool = False  # the C/N0-only rule also on the signals the model does not block
    # a correction the epoch's own residual contradicts is not applied (contradicted_corrections)
    check_corrections: bool = True
    check_sigmas: float = 2.0


class CityModelNlos:
    """The one ray-cast path: which lines of sight the city model blocks, and the model's
    shortest free single-bounce reflection for the signals that need one."""

    def __init__(self, footprints: list[Footprint], frame: EnuFrame | None = None) -> None:
        self.visibility = CityVisibility(list(footprints))
        self.walls = extrude(list(footprints))[1]
        self.shadow = None
        if frame is not None:
            from .shadow import ShadowMatching

            self.shadow = ShadowMatching(self.visibility, list(footprints), frame)

    def blocked(self, antenna_enu_m: np.ndarray, sat_dir_enu: np.ndarray) -> np.ndarray:
        return self.visibility.blocked(antenna_enu_m, sat_dir_enu)

    def blocked_share(self, antenna_enu_m: np.ndarray, sat_dir_enu: np.ndarray,
                      sigma_h_m: float | None) -> np.ndarray:
        """(n,) probability-weighted share of candidate antenna positions (the prediction, and 8
        each on rings at 1 and 2 ``sigma_h_m``) from which each line of sight is blocked."""
        d = np.asarray(sat_dir_enu, float).reshape(-1, 3)
        a = np.asarray(antenna_enu_m, float)
        if sigma_h_m is None or not np.isfinite(sigma_h_m) or sigma_h_m < 0.1:
            return self.blocked(a, d).astype(float)
        ang = np.arange(8) * np.pi / 4
        ring = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(8)])
        offs = np.vstack([np.zeros(3), sigma_h_m * ring, 2.0 * sigma_h_m * ring])
        # each candidate stands for the probability mass of its annulus of a 2-D Gaussian:
        # r < 0.5 sigma, 0.5-1.5 sigma, beyond 1.5 sigma
        m0, m1 = 1.0 - np.exp(-0.125), np.exp(-0.125) - np.exp(-1.125)
        w = np.r_[m0, np.full(8, m1 / 8), np.full(8, np.exp(-1.125) / 8)]
        o = np.repeat(a[None, :] + offs, len(d), axis=0)
        dd = np.tile(d, (len(offs), 1))
        b = self.visibility.blocked(o, dd).reshape(len(offs), len(d))
        return w @ b

    def reflection_excess(self, antenna_enu_m: np.ndarray, sat_dir_enu: np.ndarray, max_dist_m: float) -> np.ndarray:
        scene = self.visibility.scene
        return shortest_free_reflection(antenna_enu_m, sat_dir_enu, self.walls, max_dist_m,
                                        lambda o, d, t_far: ~scene.blocked(o, d, t_far))


class NlosDecider:
    """Per-epoch NLOS decisions (see the module docstring). Stateful: the wall map grows with the
    frames and the C/N0 envelope with the signals, in the order the epochs come."""

    def __init__(self, settings: NlosSettings, frame: EnuFrame, lever_arm_m: np.ndarray,
                 T_body_lidar: np.ndarray | None, footprints: list[Footprint] | None = None,
                 envelope: OnlineCn0Envelope | Cn0Envelope | None = None,
                 city: CityModelNlos | None = None) -> None:
        self.s = settings
        self.frame = frame
        self.lever = np.asarray(lever_arm_m, float)
        fps = list(footprints or [])
        self.city = None
        if settings.city_model:
            self.city = city if city is not None else (CityModelNlos(fps, frame) if fps else None)
        self.perception = None
        if settings.lidar and T_body_lidar is not None:
            T = np.asarray(T_body_lidar, float)
            self.perception = PerceptionFrontEnd(
                HeightSource(fps if settings.use_city_model_heights else [],
                             default_height_m=settings.default_height_m,
                             unmapped_observed=settings.unmapped_observed),
                T[:3, :3], T[:3, 3], fov_top_deg=settings.fov_top_deg, nlos=settings.nlos,
                seg=settings.segmentation, surf=settings.surfaces)
        self.envelope = envelope if envelope is not None else OnlineCn0Envelope()
        self.learn = isinstance(self.envelope, OnlineCn0Envelope)
        self._clear_level = RunningMedian()

    def decide(self, ep: GnssEpoch, R_enu_body: np.ndarray, t_enu_body_m: np.ndarray,
               lidar_epoch=None, sigma_h_m: float | None = None) -> EpochDecisions:
        """Decisions for ``ep`` with the body at (R_enu_body, t_enu_body_m) (the prediction);
        ``lidar_epoch``: the epoch's :class:`~pgnss_graph.navigation.lidar.LidarEpoch` or None;
        ``sigma_h_m``: horizontal standard deviation of the predicted antenna (None: exact)."""
        s = self.s
        R = np.asarray(R_enu_body, float)
        ant_enu = np.asarray(t_enu_body_m, float) + R @ self.lever
        if ep.n == 0:
            return EpochDecisions.none(ep)
        ant = self.frame.to_ecef(ant_enu)
        az, el = azimuth_elevation(ant, ep.sat_pos_ecef_m)
        d = (ep.sat_pos_ecef_m - ant) @ self.frame.R_enu_ecef.T
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        n = ep.n
        edges = None
        have_walls = False
        if self.perception is not None:
            if lidar_epoch is not None and lidar_epoch.walls is not None:
                self.perception.update_walls(lidar_epoch.walls, ep.t_s, R, np.asarray(t_enu_body_m, float))
            dec = self.perception.decide(ep.t_s, ant_enu, d, az, el)
            have_walls = len(dec.edges) > 0
            lidar_nlos, action, excess, var, edges = (dec.nlos.copy(), dec.action.astype("<U13"), dec.excess_m.copy(),
                                                      dec.extra_var_m2.copy(), dec.edges)
        else:
            lidar_nlos = np.zeros(n, bool)
            action, excess, var = np.full(n, LOS, dtype="<U13"), np.zeros(n), np.zeros(n)
        use_city = self.city is not None
        deficit = self.envelope.deficit_db(el, ep.cn0_dbhz)
        shadow = None
        ant_city = ant_enu
        if use_city and sigma_h_m is not None and sigma_h_m > s.shadow_above_sigma_m and self.city.shadow is not None:
            shadow = self.city.shadow.locate(ep, ant_enu, sigma_h_m, deficit)
        if shadow is not None:
            share, ant_city = shadow.blocked_share, shadow.antenna_enu_m
        else:
            share = self.city.blocked_share(ant_enu, d, sigma_h_m) if use_city else np.zeros(n)
        blocked = share >= s.robust_share
        geometric = lidar_nlos.copy()
        if use_city and s.complete_with_city_model:
            geometric |= blocked
            need = geometric & (action != CORRECTED)
            if need.any():
                cfg = s.nlos
                e = self.city.reflection_excess(ant_city, d[need], cfg.max_reflection_distance_m)
                idx = np.nonzero(need)[0]
                has = np.isfinite(e)
                sig_h = shadow.sigma_h_m if shadow is not None else (sigma_h_m or 0.0)
                sig_pos = 2.0 * sig_h * np.cos(el[idx[has]])
                action[idx[has]], excess[idx[has]] = CORRECTED, e[has]
                var[idx[has]] = cfg.correction_sigma_m ** 2 + sig_pos ** 2
                rest = idx[~has]
                if cfg.no_reflector == NoReflector.EXCLUDE:
                    action[rest], var[rest] = EXCLUDED, np.inf
                else:
                    action[rest], var[rest] = DOWNWEIGHTED, cfg.downweight_sigma_m ** 2
                excess[rest] = 0.0
        flag = geometric.copy()
        if s.cn0_deficit_db is not None:
            flag &= deficit > s.cn0_deficit_db
        action = np.where(flag, action, LOS).astype("<U13")
        excess = np.where(flag, excess, 0.0)
        var = np.where(flag, var, 0.0)
        if s.cn0_only_deficit_db is not None and ((not have_walls and not use_city) or s.cn0_only_where_clear):
            # no geometry at all, or (the city methods) the signals the model does not block: a
            # model covers part of a city, and where it says nothing the plain rule stays
            weak = (deficit > s.cn0_only_deficit_db) & (action == LOS) & ~blocked
            action[weak], var[weak] = DOWNWEIGHTED, s.nlos.downweight_sigma_m ** 2
        if s.drop_model_blocked != "none" and use_city:
            drop = blocked.copy() if s.drop_model_blocked == "all" else blocked & (action != CORRECTED)
            if s.drop_cn0_margin_db is not None:
                conf = np.nan_to_num(deficit, nan=np.inf) > self._clear_level.value() + s.drop_cn0_margin_db
                if s.unconfirmed_sigma_m is not None:
                    un = drop & ~conf & (action == LOS)
                    action[un], var[un] = DOWNWEIGHTED, s.unconfirmed_sigma_m ** 2
                drop &= conf
                self._clear_level.add(deficit[share <= 1.0 - s.robust_share])
            back = _restored(drop, action, deficit, ep.pr_m, s.min_kept)
            if s.max_hdop is not None:
                back |= restored_for_hdop(drop & ~back, action, share, deficit, ep.pr_m, d, ep.system, s.max_hdop)
            drop &= ~back
            if s.restored_sigma_m is not None:
                var[back] += s.restored_sigma_m ** 2
            action[drop], var[drop], excess[drop] = MODEL_BLOCKED, np.inf, 0.0
        if s.check_corrections:
            veto = contradicted_corrections(ep, self.frame.to_ecef(ant_enu), action, excess, el,
                                            sigma_h_m, s.check_sigmas)
            # the signal stays, uncorrected, with the variance a correction would have had
            action[veto], excess[veto] = DOWNWEIGHTED, 0.0
            var[veto] = s.nlos.correction_sigma_m ** 2
        if self.learn:
            self.envelope.add(el, ep.cn0_dbhz)
        return EpochDecisions(ep.sat, ep.rec_index, az, el, action, excess, var, geometric, lidar_nlos,
                              blocked, flag, deficit, edges, shadow, share if use_city else None, ant_city)


def contradicted_corrections(ep: GnssEpoch, antenna_ecef_m: np.ndarray, action: np.ndarray,
                             excess_m: np.ndarray, el_rad: np.ndarray, sigma_h_m: float | None,
                             n_sigmas: float = 2.0, noise_m: float = 1.0, min_clock_signals: int = 3) -> np.ndarray:
    """(n,) bool: corrected signals whose own residual contradicts the correction.

    At the predicted antenna, each constellation's receiver clock is the median residual of its
    signals decided line of sight (at least ``min_clock_signals``, else nothing is tested there).
    A corrected signal's residual e is then a measured excess path: the reflection model's
    excess d is contradicted when e lies nearer zero than d (e < d / 2) and the two are
    ``n_sigmas`` residual standard deviations apart (d > n_sigmas sqrt(noise^2 + (sigma_h cos
    el)^2), the prediction's horizontal error seen along the line of sight); otherwise the test
    cannot tell and the correction stands. Why: the detector flags line-of-sight signals too
    (foliage and low walls dim them; a map's footprint error moves a roof edge across the line of
    sight), and the model's mirror-image excess of a wall that does not reflect them moves the fix
    by metres. On the family's low-rise cities (never tuned on) this rule takes the corrected
    signals' mean |residual| from 9.6 to 4.0 m (old town) and 18.3 to 2.6 m (nordic), and leaves
    every specularly reflected signal of the built-in canyon corrected (298 of 298, one or two
    bounces).

    Everything is of the epoch itself and the prediction: causal.
    """
    from ..gnss.constants import C_M_S
    from ..gnss.geometry import geometric_range_m

    n = ep.n
    corrected = (np.asarray(action) == CORRECTED) & (np.asarray(excess_m) > 0)
    out = np.zeros(n, bool)
    if not corrected.any() or not np.isfinite(antenna_ecef_m).all():
        return out
    rng, _ = geometric_range_m(ep.sat_pos_ecef_m, np.asarray(antenna_ecef_m, float))
    r = ep.pr_m - rng + C_M_S * ep.sat_clk_s
    los = (np.asarray(action) == LOS) & np.isfinite(r)
    e = np.full(n, np.nan)
    for sys_ in np.unique(ep.system):
        m = ep.system == sys_
        if (m & los).sum() >= min_clock_signals:
            e[m] = r[m] - np.median(r[m & los])
    sig_h = 0.0 if sigma_h_m is None or not np.isfinite(sigma_h_m) else float(sigma_h_m)
    sig_r = np.sqrt(noise_m ** 2 + (sig_h * np.cos(el_rad)) ** 2)
    with np.errstate(invalid="ignore"):
        out = corrected & np.isfinite(e) & (e < 0.5 * excess_m) & (excess_m > n_sigmas * sig_r)
    return out


class RunningMedian:
    """Median of the values seen so far, in 0.5 dB bins (causal; 0 before ``min_count``)."""

    def __init__(self, lo: float = -20.0, hi: float = 60.0, step: float = 0.5, min_count: int = 50) -> None:
        self.lo, self.step, self.min_count = lo, step, min_count
        self.counts = np.zeros(int(round((hi - lo) / step)) + 1)

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, float)
        x = x[np.isfinite(x)]
        i = np.clip(np.round((x - self.lo) / self.step).astype(int), 0, self.counts.size - 1)
        np.add.at(self.counts, i, 1.0)

    def value(self) -> float:
        n = self.counts.sum()
        if n < self.min_count:
            return 0.0
        return float(self.lo + self.step * np.searchsorted(np.cumsum(self.counts), 0.5 * n))


def _restored(drop: np.ndarray, action: np.ndarray, deficit: np.ndarray, pr_m: np.ndarray, min_kept: int,
              max_deficit_db: float = np.inf) -> np.ndarray:
    """(n,) bool: model-blocked signals kept (with the correction or down-weighting decided for
    them, line of sight where their C/N0 says so) so that ``min_kept`` remain, strongest first;
    only those within ``max_deficit_db`` of the LOS C/N0 envelope."""
    out = np.zeros(drop.size, bool)
    usable = np.isfinite(pr_m)
    kept = int((usable & ~drop & (action != EXCLUDED)).sum())
    need = min_kept - kept
    if need <= 0:
        return out
    cand = np.flatnonzero(drop & usable & (np.nan_to_num(deficit, nan=np.inf) <= max_deficit_db))
    cand = cand[np.argsort(np.nan_to_num(deficit[cand], nan=np.inf), kind="stable")][:need]
    out[cand] = True
    return out


def hdop(dir_enu: np.ndarray, system: np.ndarray) -> float:
    """Horizontal dilution of precision of unit lines of sight ``dir_enu`` (n, 3), ENU, with one
    receiver clock per constellation in ``system`` (n,); inf where the geometry is singular."""
    sy = np.unique(system)
    if len(dir_enu) < 3 + sy.size:
        return np.inf
    G = np.column_stack([-np.asarray(dir_enu, float)] + [(system == q).astype(float) for q in sy])
    N = G.T @ G
    if np.linalg.cond(N) > 1e12:
        return np.inf
    Q = np.linalg.inv(N)
    return float(np.sqrt(max(Q[0, 0] + Q[1, 1], 0.0)))


def restored_for_hdop(drop: np.ndarray, action: np.ndarray, share: np.ndarray, deficit: np.ndarray,
                       pr_m: np.ndarray, dir_enu: np.ndarray, system: np.ndarray, max_hdop: float) -> np.ndarray:
    """(n,) bool: dropped signals brought back, least blocked first (then strongest), until the
    signals kept give an HDOP within ``max_hdop`` at the prediction (or none is left to restore)."""
    out = np.zeros(drop.size, bool)
    usable = np.isfinite(pr_m)
    keep = usable & ~drop & (action != EXCLUDED)
    cand = np.flatnonzero(drop & usable)
    cand = cand[np.lexsort((np.nan_to_num(deficit[cand], nan=np.inf), np.round(share[cand], 3)))]
    for c in cand:
        if hdop(dir_enu[keep], system[keep]) <= max_hdop:
            break
        keep[c] = out[c] = True
    return out


@dataclass
class RecordDecisions:
    """A navigator's decisions spread over the records of the code observables they index
    (``GnssInputs.rover``): every array is (n_records,); records never decided are 'los' and
    not ``evaluated``."""

    action: np.ndarray
    nlos: np.ndarray
    geometric_nlos: np.ndarray
    lidar_nlos: np.ndarray
    model_blocked: np.ndarray
    excess_m: np.ndarray
    extra_var_m2: np.ndarray
    cn0_deficit_db: np.ndarray
    el_rad: np.ndarray
    az_rad: np.ndarray
    evaluated: np.ndarray

    def corrected_epochs(self, record_epoch: np.ndarray, n_epochs: int) -> np.ndarray:
        """(n_epochs,) whether any record of the epoch was corrected (``record_epoch``: the
        observables' ``epoch`` array)."""
        out = np.zeros(n_epochs, bool)
        out[np.asarray(record_epoch)[self.action == CORRECTED]] = True
        return out


def decisions_per_record(records, n_records: int) -> RecordDecisions:
    """The per-epoch decisions of a navigator's ``records`` as per-record arrays."""
    z = np.zeros(n_records, bool)
    out = RecordDecisions(np.full(n_records, LOS, dtype="<U13"), z.copy(), z.copy(), z.copy(), z.copy(),
                          np.zeros(n_records), np.zeros(n_records), np.zeros(n_records),
                          np.full(n_records, np.nan), np.full(n_records, np.nan), z.copy())
    for r in records:
        d = r.decisions
        if d is None or d.rec_index.size == 0:
            continue
        i = d.rec_index
        out.action[i], out.nlos[i] = d.action, d.nlos
        out.geometric_nlos[i], out.lidar_nlos[i] = d.geometric_nlos, d.lidar_nlos
        out.model_blocked[i], out.excess_m[i], out.extra_var_m2[i] = d.model_blocked, d.excess_m, d.extra_var_m2
        out.cn0_deficit_db[i], out.el_rad[i], out.az_rad[i] = d.cn0_deficit_db, d.el_rad, d.az_rad
        out.evaluated[i] = True
    return out


__all__ = ["EpochDecisions", "NlosSettings", "NlosDecider", "CityModelNlos", "MODEL_BLOCKED", "RecordDecisions",
           "decisions_per_record", "hdop", "restored_for_hdop", "RunningMedian"]
