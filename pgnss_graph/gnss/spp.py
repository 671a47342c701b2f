"""Snapshot position solvers: LS, WLS and (through ``dgnss``) code-differential, with RAIM-FDE.

Every epoch is solved independently, but all epochs are solved *at once*: the Gauss-Newton
normal equations of all epochs are accumulated with ``np.bincount`` and solved as one stack of
small systems. This is what makes a 1,760-epoch file take tens of milliseconds in Python.

Measurement model of record i (satellite s of system k at epoch e), metres:

    pr_i - extra_i = |r_s - r_e| + sagnac - c dts_i + b_{e,k} + I_i + T_i + noise

with one receiver clock ``b_{e,k}`` per constellation (``clock_systems``), Klobuchar ``I`` and
Saastamoinen ``T`` (each optional), and ``extra`` a known correction (the base-station
correction in DGNSS). State per epoch: ECEF position (3) + active clocks. An epoch needs at least
3 + (number of constellations it uses) satellites; otherwise it is marked unavailable, with the
reason.

Weights: ``uniform`` (LS; variance sigma0^2) or ``herrera`` (WLS; sigma0^2 q(el, C/N0), see
``weighting``). Fault detection and exclusion: the weighted sum of squared residuals is tested
against the chi-square quantile of the epoch's redundancy at false-alarm probability ``fde_p_fa``;
while an epoch fails and keeps redundancy, the record with the largest standardised residual
``w v^2 / (1 - h_ii)`` is excluded and the epoch re-solved.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from pydantic import BaseModel, ConfigDict

from ..frames import ecef_to_geodetic, rotation_enu_from_ecef
from .atmosphere import (DEFAULT_KLOBUCHAR_ALPHA, DEFAULT_KLOBUCHAR_BETA, klobuchar_delay_m,
                         saastamoinen_delay_m)
from .constants import C_M_S, F_L1_HZ
from .geometry import geometric_range_m
from .observables import RECORD_REASONS, CodeObservables
from .rinex.nav import NavData
from ..methods import SNAPSHOT_METHODS, Method
from .stats import chi2_isf
from .weighting import herrera_variance_factor

log = logging.getLogger("pgnss_graph.spp")


class Weighting(str, Enum):
    UNIFORM = "uniform"
    HERRERA = "herrera"


class SppConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    """Settings of the snapshot solver.

    Attributes
    ----------
    elev_mask_deg : satellites below are not used, degrees
    cn0_mask_dbhz : satellites below are not used (records without C/N0 pass), dB-Hz
    weighting : 'uniform' (LS) or 'herrera' (WLS)
    sigma0_m : pseudorange standard deviation at zenith / strong signal, metres
    iono, tropo : apply Klobuchar / Saastamoinen models
    fde : run fault detection and exclusion
    fde_p_fa : false-alarm probability of the chi-square test
    fde_max_exclusions : at most this many records excluded per epoch
    max_iterations : Gauss-Newton iterations per solve
    max_height_m : solutions higher or lower (|h|) than this are rejected as diverged
    max_gdop : solutions with a larger geometric DOP are rejected (RTKLIB's default, 30)
    robust : 'none', 'huber' or 'cauchy' M-estimator before FDE (reweights every iteration)
    robust_k : tuning constant on the standardised residual (Cauchy 2.385 and Huber 1.345 give
        95 % efficiency for Gaussian noise)
    robust_iterations : iterations of the reweighted solve
    """

    elev_mask_deg: float = 15.0
    cn0_mask_dbhz: float = 0.0
    weighting: Weighting = Weighting.HERRERA
    sigma0_m: float = 3.0
    iono: bool = True
    tropo: bool = True
    fde: bool = True
    fde_p_fa: float = 1e-3
    fde_max_exclusions: int = 6
    max_iterations: int = 10
    max_height_m: float = 100_000.0
    max_gdop: float = 30.0
    robust: str = "cauchy"
    robust_k: float = 2.385
    robust_iterations: int = 8

    @classmethod
    def for_method(cls, method: Method | str, **overrides) -> "SppConfig":
        m = Method(method)
        if m not in SNAPSHOT_METHODS:
            raise ValueError(f"{m.value} is not a snapshot method ({', '.join(x.value for x in SNAPSHOT_METHODS)})")
        base = {Method.LS: dict(weighting=Weighting.UNIFORM, fde=False),
                Method.WLS: {}, Method.DGNSS: dict(iono=False)}[m]
        base.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**base)


@dataclass
class SnapshotSolution:
    """Per-epoch snapshot solutions of one receiver.

    Attributes
    ----------
    epoch_week, epoch_tow_s : (n_epochs,) receiver time tags
    week, tow_s : (n_epochs,) solution time = tag - receiver clock / c (GPS time); the tag where
        unavailable
    available : (n_epochs,) bool
    status : (n_epochs,) 'fix', 'dgnss' or 'unavailable'
    reason : (n_epochs,) why an epoch is unavailable ('' where available)
    pos_ecef_m : (n_epochs, 3) antenna position, NaN where unavailable
    clock_m : (n_epochs, n_systems) receiver clock per system of ``clock_systems``, metres (NaN if
        the system was not used in that epoch)
    cov_ecef_m2 : (n_epochs, 3, 3) position covariance (a priori weights), NaN where unavailable
    n_sat : (n_epochs,) satellites used
    gdop, pdop, hdop, vdop : (n_epochs,)
    rec_used : (n_records,) records used in the final solution
    rec_residual_m : (n_records,) post-fit residuals (NaN where not computed)
    rec_el_rad, rec_az_rad : (n_records,) from the solution (NaN where unknown)
    rec_excluded : (n_records,) excluded by FDE
    """

    epoch_week: np.ndarray
    epoch_tow_s: np.ndarray
    week: np.ndarray
    tow_s: np.ndarray
    available: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    pos_ecef_m: np.ndarray
    clock_m: np.ndarray
    clock_systems: list[str]
    cov_ecef_m2: np.ndarray
    n_sat: np.ndarray
    gdop: np.ndarray
    pdop: np.ndarray
    hdop: np.ndarray
    vdop: np.ndarray
    rec_used: np.ndarray
    rec_residual_m: np.ndarray
    rec_el_rad: np.ndarray
    rec_az_rad: np.ndarray
    rec_excluded: np.ndarray
    method: str = "wls"
    config: SppConfig = field(default_factory=SppConfig)

    @property
    def n_epochs(self) -> int:
        return int(self.epoch_tow_s.size)

    @property
    def availability(self) -> float:
        return float(np.mean(self.available)) if self.n_epochs else 0.0


def _accumulate(ep: np.ndarray, n_ep: int, h: np.ndarray, w: np.ndarray,
                v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch normal matrices sum(w h h^T) (n_ep, k, k) and vectors sum(w h v) (n_ep, k).

    ``ep`` must be sorted (records come epoch by epoch), so sums are contiguous segments.
    """
    k = h.shape[1]
    nmat = np.zeros((n_ep, k, k))
    bvec = np.zeros((n_ep, k))
    if ep.size == 0:
        return nmat, bvec
    wh = w[:, None] * h
    starts = np.flatnonzero(np.r_[True, ep[1:] != ep[:-1]])
    eps = ep[starts]
    outer = (wh[:, :, None] * h[:, None, :]).reshape(-1, k * k)
    nmat[eps] = np.add.reduceat(outer, starts, axis=0).reshape(-1, k, k)
    bvec[eps] = np.add.reduceat(wh * v[:, None], starts, axis=0)
    return nmat, bvec


def _solve_stack(nmat: np.ndarray, bvec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve each k x k system; returns (solution (n, k), ok (n,)). Singular systems -> ok=False."""
    n, k = bvec.shape
    ok = np.ones(n, bool)
    try:
        x = np.linalg.solve(nmat, bvec[..., None])[..., 0]
    except np.linalg.LinAlgError:
        x = np.zeros_like(bvec)
        for i in range(n):
            try:
                x[i] = np.linalg.solve(nmat[i], bvec[i])
            except np.linalg.LinAlgError:
                ok[i] = False
    # Numerically singular systems can "succeed" with huge values; check the conditioning.
    cond_bad = ~np.isfinite(x).all(axis=1)
    ok &= ~cond_bad
    x[~ok] = 0.0
    return x, ok


class _Problem:
    """Vectorised state of a multi-epoch snapshot solve."""

    def __init__(self, co: CodeObservables, cfg: SppConfig, extra_m: np.ndarray | None,
                 var_extra_m2: np.ndarray | None, nav: NavData | None,
                 x0_ecef_m: np.ndarray | None) -> None:
        self.co, self.cfg = co, cfg
        self.n_ep = co.n_epochs
        self.systems = co.systems()
        self.k = 3 + len(self.systems)
        sys_index = {s: i for i, s in enumerate(self.systems)}
        self.rec_sys = np.array([sys_index.get(s, -1) for s in co.system], dtype=np.int64)
        self.extra = np.zeros(co.pr_m.size) if extra_m is None else np.asarray(extra_m, float)
        self.var_extra = (np.zeros(co.pr_m.size) if var_extra_m2 is None
                          else np.asarray(var_extra_m2, float))
        self.cand = co.usable & (self.rec_sys >= 0) & np.isfinite(self.extra)
        alpha, beta = DEFAULT_KLOBUCHAR_ALPHA, DEFAULT_KLOBUCHAR_BETA
        if nav is not None:
            alpha, beta = nav.iono.get("GPS", nav.iono.get("BDS", (alpha, beta)))
        self.alpha, self.beta = alpha, beta
        self.x = np.zeros((self.n_ep, 3))
        if x0_ecef_m is not None:
            self.x[:] = np.asarray(x0_ecef_m, float).reshape(1, 3)
        self.clk = np.zeros((self.n_ep, len(self.systems)))
        self.ok = np.ones(self.n_ep, bool)
        # Frequencies scale the L1 Klobuchar delay: (f_L1 / f)^2 = (lambda / lambda_L1)^2.
        self.iono_scale = (co.wavelength_m / (C_M_S / F_L1_HZ)) ** 2

    def geometry(self, x: np.ndarray):
        co = self.co
        rx = x[co.epoch]
        rng, los = geometric_range_m(co.sat_pos_ecef_m, rx)
        return rx, rng, los

    def elevations(self, x: np.ndarray, idx: np.ndarray):
        """Azimuth/elevation and receiver geodetic coordinates for records ``idx``."""
        co = self.co
        lat_e, lon_e, h_e = ecef_to_geodetic(x)
        ep = co.epoch[idx]
        lat, lon, hgt = lat_e[ep], lon_e[ep], h_e[ep]
        d = co.sat_pos_ecef_m[idx] - x[ep]
        sl, cl, so, cO = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
        e = -so * d[:, 0] + cO * d[:, 1]
        nn = -sl * cO * d[:, 0] - sl * so * d[:, 1] + cl * d[:, 2]
        u = cl * cO * d[:, 0] + cl * so * d[:, 1] + sl * d[:, 2]
        az = np.mod(np.arctan2(e, nn), 2 * np.pi)
        el = np.arctan2(u, np.hypot(e, nn))
        return az, el, lat, lon, hgt

    def model_terms(self, idx: np.ndarray, az, el, lat, lon, hgt) -> np.ndarray:
        co, cfg = self.co, self.cfg
        corr = np.zeros(idx.size)
        if cfg.iono:
            corr += self.iono_scale[idx] * klobuchar_delay_m(
                lat, lon, az, el, co.epoch_tow_s[co.epoch[idx]], self.alpha, self.beta)
        if cfg.tropo:
            corr += saastamoinen_delay_m(lat, hgt, el)
        return corr

    def _rows(self, idx: np.ndarray, los: np.ndarray) -> np.ndarray:
        h = np.zeros((idx.size, self.k))
        h[:, :3] = -los
        h[np.arange(idx.size), 3 + self.rec_sys[idx]] = 1.0
        return h

    def _pin_absent(self, nmat: np.ndarray, solving: np.ndarray) -> None:
        """Clocks of systems absent from an epoch get a unit diagonal (zero update)."""
        diag = np.einsum("nii->ni", nmat)
        absent = diag[:, 3:] == 0.0
        nmat[:, 3:, 3:] += np.einsum("ni,ij->nij", absent.astype(float), np.eye(self.k - 3))
        nmat[~solving] = np.eye(self.k)

    def gauss_newton(self, active: np.ndarray, weights: np.ndarray, use_models: bool,
                     tol_m: float, max_iter: int,
                     robust: tuple[str, float] | None = None) -> np.ndarray:
        """Iterate the epochs that have active records; others keep their state.

        Atmospheric terms are evaluated at the starting point and held during the iterations
        (they change by millimetres over the tens of metres a solve moves), then re-evaluated
        for the final residuals. Returns per-record residuals (NaN where not active).
        """
        co = self.co
        idx = np.nonzero(active)[0]
        ep = co.epoch[idx]
        resid = np.full(co.pr_m.size, np.nan)
        solving = self._enough(active)
        w = weights[idx]
        terms = self._terms(idx) if use_models else 0.0
        base = co.pr_m[idx] - self.extra[idx] + C_M_S * co.sat_clk_s[idx] - terms
        sys_i = self.rec_sys[idx]
        for _ in range(max_iter):
            rng, los = geometric_range_m(co.sat_pos_ecef_m[idx], self.x[ep])
            v = base - rng - self.clk[ep, sys_i]
            if robust is not None:
                w = weights[idx] * _robust_factor(v * np.sqrt(weights[idx]), *robust)
            h = self._rows(idx, los)
            nmat, bvec = _accumulate(ep, self.n_ep, h, w, v)
            self._pin_absent(nmat, solving)
            bvec[~solving] = 0.0
            dx, ok = _solve_stack(nmat, bvec)
            self.ok &= ok | ~solving
            self.x += dx[:, :3]
            self.clk += dx[:, 3:]
            if np.max(np.abs(dx[:, :3]), initial=0.0) < tol_m:
                break
        if use_models:
            terms = self._terms(idx)
            base = co.pr_m[idx] - self.extra[idx] + C_M_S * co.sat_clk_s[idx] - terms
        rng, los = geometric_range_m(co.sat_pos_ecef_m[idx], self.x[ep])
        resid[idx] = base - rng - self.clk[ep, sys_i]
        self.last_idx, self.last_h = idx, self._rows(idx, los)
        return resid

    def _terms(self, idx: np.ndarray) -> np.ndarray:
        az, el, lat, lon, hgt = self.elevations(self.x, idx)
        return self.model_terms(idx, az, el, lat, lon, hgt)

    def counts(self, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per epoch: number of active records and number of unknowns."""
        co = self.co
        n = np.bincount(co.epoch[active], minlength=self.n_ep)
        per_sys = np.zeros((self.n_ep, len(self.systems)), bool)
        per_sys[co.epoch[active], self.rec_sys[active]] = True
        return n, 3 + per_sys.sum(axis=1)

    def _enough(self, active: np.ndarray) -> np.ndarray:
        n, k = self.counts(active)
        return n >= k


def solve_snapshot(co: CodeObservables, cfg: SppConfig, nav: NavData | None = None,
                   x0_ecef_m: np.ndarray | None = None, extra_m: np.ndarray | None = None,
                   var_extra_m2: np.ndarray | None = None, method: str = "wls",
                   fix_status: str = "fix") -> SnapshotSolution:
    """Solve every epoch of ``co`` independently.

    Parameters
    ----------
    co : code observables with satellite states
    cfg : solver settings
    nav : navigation data (for Klobuchar coefficients); defaults are used when None
    x0_ecef_m : (3,) starting point (header approximate position); Earth centre when None
    extra_m : (n_records,) known correction subtracted from each pseudorange (DGNSS), metres;
        NaN marks records without a correction
    var_extra_m2 : (n_records,) variance added to each record's (for the correction's noise)
    method : name written into the solution
    fix_status : status string of available epochs ('fix' or 'dgnss')
    """
    p = _Problem(co, cfg, extra_m, var_extra_m2, nav, x0_ecef_m)
    n_rec = co.pr_m.size
    reason = np.array([""] * p.n_ep, dtype=object)
    if not p.systems:
        return _empty_solution(co, cfg, method, "no usable satellite in the file")

    # Phase 1: coarse position from every candidate, no models, equal weights.
    ones = np.ones(n_rec)
    p.gauss_newton(p.cand, ones, use_models=False, tol_m=1.0, max_iter=12)

    # Phase 2: masks and weights from the coarse geometry, then the full model.
    idx = np.nonzero(p.cand)[0]
    az = np.full(n_rec, np.nan)
    el = np.full(n_rec, np.nan)
    a_, e_, *_ = p.elevations(p.x, idx)
    az[idx], el[idx] = a_, e_
    # Epochs phase 1 could not solve have no geometry: their elevations are unknown, not low.
    coarse_ok = p._enough(p.cand) & p.ok
    el[~coarse_ok[co.epoch]] = np.nan
    below = p.cand & (el < np.deg2rad(cfg.elev_mask_deg))
    weak = p.cand & (co.cn0_dbhz < cfg.cn0_mask_dbhz)
    active = p.cand & ~below & ~weak
    if cfg.weighting == Weighting.HERRERA:
        q = herrera_variance_factor(np.where(np.isfinite(el), el, np.pi / 2), co.cn0_dbhz)
    else:
        q = np.ones(n_rec)
    var = cfg.sigma0_m**2 * q + p.var_extra
    w = 1.0 / var
    p.ok[:] = True
    resid = p.gauss_newton(active, w, use_models=True, tol_m=1e-4, max_iter=cfg.max_iterations)

    if cfg.robust != "none":
        # Iteratively reweighted least squares: the weights follow the residuals at every
        # Gauss-Newton step (M-estimation), then FDE works on the a priori weights.
        resid = p.gauss_newton(active, w, use_models=True, tol_m=1e-3,
                               max_iter=cfg.robust_iterations, robust=(cfg.robust, cfg.robust_k))
    excluded = np.zeros(n_rec, bool)
    if cfg.fde:
        for _ in range(cfg.fde_max_exclusions):
            n, k = p.counts(active)
            dof = n - k
            ep = co.epoch[active]
            ssr = np.bincount(ep, weights=w[active] * resid[active] ** 2, minlength=p.n_ep)
            thr = np.array([chi2_isf(cfg.fde_p_fa, int(d)) if d >= 1 else np.inf for d in dof])
            # Excluding needs redundancy to remain: dof >= 1 now, so dof >= 0 after.
            failing = (ssr > thr) & (dof >= 1) & p.ok
            if not np.any(failing):
                break
            # Standardised residuals w v^2 / (1 - h_ii) with leverage h_ii = w h N^-1 h^T.
            hidx = np.nonzero(active & failing[co.epoch])[0]
            _, _, los = p.geometry(p.x)
            h = p._rows(hidx, los[hidx])
            nmat, _ = _accumulate(co.epoch[hidx], p.n_ep, h, w[hidx], np.zeros(hidx.size))
            p._pin_absent(nmat, failing)
            ninv = np.linalg.pinv(nmat)
            lev = w[hidx] * np.einsum("ni,nij,nj->n", h, ninv[co.epoch[hidx]], h)
            stat = np.full(n_rec, -np.inf)
            stat[hidx] = w[hidx] * resid[hidx] ** 2 / np.maximum(1.0 - lev, 1e-6)
            # Largest statistic per failing epoch.
            order = np.lexsort((-stat, co.epoch))
            first = np.ones(order.size, bool)
            first[1:] = co.epoch[order][1:] != co.epoch[order][:-1]
            worst = order[first]
            worst = worst[np.isfinite(stat[worst])]
            if worst.size == 0:
                break
            active[worst] = False
            excluded[worst] = True
            redo = active & failing[co.epoch]
            r_new = p.gauss_newton(redo, w, use_models=True, tol_m=1e-3,
                                   max_iter=cfg.max_iterations)
            resid[redo] = r_new[redo]
            resid[worst] = _residual_of(p, worst)

    # Availability and quality.
    n, k = p.counts(active)
    enough = n >= k
    lat, lon, hgt = ecef_to_geodetic(p.x)
    sane = np.isfinite(p.x).all(axis=1) & (np.abs(hgt) < cfg.max_height_m)
    available = enough & p.ok & sane
    for e in np.nonzero(~available)[0]:
        if not enough[e]:
            reason[e] = _why_too_few(co, e, active, below, weak, excluded, int(n[e]), int(k[e]))
        elif not p.ok[e]:
            reason[e] = "singular geometry"
        else:
            reason[e] = f"solution diverged (height {hgt[e]:.0f} m)"
    pos = np.where(available[:, None], p.x, np.nan)
    clk = np.where(available[:, None], p.clk, np.nan)
    per_sys = np.zeros((p.n_ep, len(p.systems)), bool)
    per_sys[co.epoch[active], p.rec_sys[active]] = True
    clk = np.where(per_sys, clk, np.nan)

    # Covariance and DOPs at the solution.
    idx = np.nonzero(active)[0]
    _, _, los = p.geometry(p.x)
    h = p._rows(idx, los[idx])
    nw, _ = _accumulate(co.epoch[idx], p.n_ep, h, w[idx], np.zeros(idx.size))
    nu, _ = _accumulate(co.epoch[idx], p.n_ep, h, np.ones(idx.size), np.zeros(idx.size))
    for m in (nw, nu):
        p._pin_absent(m, available)
    cov = np.linalg.inv(nw)[:, :3, :3]
    qu = np.linalg.inv(nu)
    cov[~available] = np.nan
    gdop = np.sqrt(np.einsum("nii->n", qu) - np.sum(np.where(per_sys, 0.0,
                                                             np.einsum("nii->ni", qu)[:, 3:]), axis=1))
    pdop = np.sqrt(np.einsum("nii->n", qu[:, :3, :3]))
    hdop = np.full(p.n_ep, np.nan)
    vdop = np.full(p.n_ep, np.nan)
    for e in np.nonzero(available)[0]:
        r = rotation_enu_from_ecef(lat[e], lon[e])
        q_enu = r @ qu[e, :3, :3] @ r.T
        hdop[e] = np.sqrt(q_enu[0, 0] + q_enu[1, 1])
        vdop[e] = np.sqrt(q_enu[2, 2])
    weak = available & ~(gdop <= cfg.max_gdop)
    for e in np.nonzero(weak)[0]:
        reason[e] = f"GDOP above {cfg.max_gdop:.0f} ({gdop[e]:.0f})"
    available &= ~weak
    pos[weak] = np.nan
    clk[weak] = np.nan
    cov[weak] = np.nan
    gdop[~available] = np.nan
    pdop[~available] = np.nan
    hdop[~available] = np.nan
    vdop[~available] = np.nan

    # Solution time: the tag corrected by the receiver clock of the first system used.
    first_clk = np.full(p.n_ep, np.nan)
    for j in range(len(p.systems) - 1, -1, -1):
        first_clk = np.where(np.isfinite(clk[:, j]), clk[:, j], first_clk)
    shift = np.where(np.isfinite(first_clk), first_clk / C_M_S, 0.0)
    week, tow = co.epoch_week.copy(), co.epoch_tow_s - shift

    resid_out = np.full(n_rec, np.nan)
    resid_out[active] = resid[active]
    resid_out[excluded] = resid[excluded]
    status = np.where(available, fix_status, "unavailable")
    el_out = np.full(n_rec, np.nan)
    az_out = np.full(n_rec, np.nan)
    if idx.size:
        a_, e_, *_ = p.elevations(p.x, np.nonzero(p.cand)[0])
        az_out[p.cand], el_out[p.cand] = a_, e_
    return SnapshotSolution(
        epoch_week=co.epoch_week, epoch_tow_s=co.epoch_tow_s, week=week, tow_s=tow,
        available=available, status=status, reason=reason.astype(str), pos_ecef_m=pos,
        clock_m=clk, clock_systems=list(p.systems), cov_ecef_m2=cov,
        n_sat=np.where(available, n, 0), gdop=gdop, pdop=pdop, hdop=hdop, vdop=vdop,
        rec_used=active & available[co.epoch], rec_residual_m=resid_out, rec_el_rad=el_out,
        rec_az_rad=az_out, rec_excluded=excluded, method=method, config=cfg)


def _robust_factor(u: np.ndarray, kind: str, k: float) -> np.ndarray:
    """IRLS weight factor for standardised residuals u (Huber or Cauchy)."""
    a = np.abs(u)
    if kind == "huber":
        return np.where(a <= k, 1.0, k / np.maximum(a, 1e-12))
    if kind == "cauchy":
        return 1.0 / (1.0 + (a / k) ** 2)
    raise ValueError(f"unknown robust kernel {kind!r} (none, huber, cauchy)")


def _residual_of(p: _Problem, idx: np.ndarray) -> np.ndarray:
    """Residuals of (possibly excluded) records at the current states, full model."""
    co = p.co
    ep = co.epoch[idx]
    terms = p._terms(idx)
    rng, _ = geometric_range_m(co.sat_pos_ecef_m[idx], p.x[ep])
    return (co.pr_m[idx] - p.extra[idx] + C_M_S * co.sat_clk_s[idx] - terms - rng
            - p.clk[ep, p.rec_sys[idx]])


def _why_too_few(co: CodeObservables, e: int, active, below, weak, excluded, n: int, k: int) -> str:
    m = co.epoch == e
    parts = []
    if np.any(below[m]):
        parts.append(f"{int(np.sum(below[m]))} below the elevation mask")
    if np.any(weak[m]):
        parts.append(f"{int(np.sum(weak[m]))} below the C/N0 mask")
    if np.any(excluded[m]):
        parts.append(f"{int(np.sum(excluded[m]))} excluded by FDE")
    st = co.status[m]
    for code in np.unique(st[st != 0]):
        parts.append(f"{int(np.sum(st == code))} {RECORD_REASONS[int(code)]}")
    detail = (": " + "; ".join(parts)) if parts else ""
    return f"too few satellites: {n} usable for {k} unknowns ({int(np.sum(m))} tracked{detail})"


def _empty_solution(co: CodeObservables, cfg: SppConfig, method: str, why: str) -> SnapshotSolution:
    n_ep, n_rec = co.n_epochs, co.pr_m.size
    nan_ep = np.full(n_ep, np.nan)
    return SnapshotSolution(
        epoch_week=co.epoch_week, epoch_tow_s=co.epoch_tow_s, week=co.epoch_week.copy(),
        tow_s=co.epoch_tow_s.copy(), available=np.zeros(n_ep, bool),
        status=np.full(n_ep, "unavailable"), reason=np.full(n_ep, why), pos_ecef_m=np.full((n_ep, 3), np.nan),
        clock_m=np.zeros((n_ep, 0)), clock_systems=[], cov_ecef_m2=np.full((n_ep, 3, 3), np.nan),
        n_sat=np.zeros(n_ep, int), gdop=nan_ep, pdop=nan_ep.copy(), hdop=nan_ep.copy(),
        vdop=nan_ep.copy(), rec_used=np.zeros(n_rec, bool), rec_residual_m=np.full(n_rec, np.nan),
        rec_el_rad=np.full(n_rec, np.nan), rec_az_rad=np.full(n_rec, np.nan),
        rec_excluded=np.zeros(n_rec, bool), method=method, config=cfg)
