"""Code-differential positioning (DGNSS) against a base station at a known position.

Between-receiver single differences, formed as base-station corrections: for satellite s seen by
the base at its own epoch, with the satellite state computed at the *base's* transmit time,

    corr_s = pr_base,s - (|r_s - r_base| + sagnac - c dts_s + T_base,s)
           = c dt_base + I_s + (orbit and clock errors) + noise.

The rover's pseudorange minus ``corr_s`` (satellite state at the *rover's* transmit time) then
obeys the single-point model with the receiver clock replaced by the clock difference and no
ionosphere: the broadcast orbit/clock errors and the ionosphere cancel over short baselines. The
base clock is absorbed per epoch and per constellation, so base clock jumps do not matter. The
tropospheric delay is modelled at both ends (bases often sit on roofs tens of metres above the
rover). Corrections are used up to ``max_age_s`` old (nearest base epoch in time).
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import PgnssError
from .atmosphere import saastamoinen_delay_m
from .constants import C_M_S
from .geometry import geometric_range_m
from .observables import CodeObservables
from .rinex.nav import NavData
from .spp import SnapshotSolution, SppConfig, solve_snapshot
from .time import gps_seconds
from .weighting import pseudorange_variance_m2
from ..frames import azimuth_elevation, ecef_to_geodetic

log = logging.getLogger("pgnss_graph.dgnss")


def base_corrections(base: CodeObservables, base_pos_ecef_m: np.ndarray, cfg: SppConfig,
                     variance_model: str = "herrera", snr_floor_m: float = 0.5
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pseudorange corrections of every base record.

    ``variance_model``/``snr_floor_m``: the base records' variance
    (:func:`~pgnss_graph.gnss.weighting.pseudorange_variance_m2` with ``cfg.sigma0_m``), the
    model the rover's records take, so that a double difference's covariance is of one model.

    Returns
    -------
    corr_m : (n_base_records,) correction, NaN where the record is unusable or below the mask
    var_m2 : (n_base_records,) its variance (the base's own weighting model)
    el_rad : (n_base_records,) elevation seen from the base
    """
    pos = np.asarray(base_pos_ecef_m, float).reshape(3)
    rng, _ = geometric_range_m(base.sat_pos_ecef_m, pos)
    _, el = azimuth_elevation(pos, np.where(np.isfinite(base.sat_pos_ecef_m), base.sat_pos_ecef_m, 0.0))
    lat, _, h = ecef_to_geodetic(pos)
    trop = saastamoinen_delay_m(lat, h, el) if cfg.tropo else 0.0
    corr = base.pr_m - (rng - C_M_S * base.sat_clk_s + trop)
    ok = base.usable & (el >= np.deg2rad(cfg.elev_mask_deg)) & np.isfinite(corr)
    if cfg.cn0_mask_dbhz > 0:
        ok &= ~(base.cn0_dbhz < cfg.cn0_mask_dbhz)
    corr = np.where(ok, corr, np.nan)
    var = pseudorange_variance_m2(variance_model, el, base.cn0_dbhz, cfg.sigma0_m, snr_floor_m)
    return corr, var, el


def record_corrections(rover: CodeObservables, base: CodeObservables, base_pos_ecef_m: np.ndarray,
                       cfg: SppConfig, max_age_s: float = 30.0, causal: bool = False,
                       tolerance_s: float = 0.05, variance_model: str = "herrera",
                       snr_floor_m: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base correction for every rover record (the base record of the same satellite at the base
    epoch nearest in time, within ``max_age_s``).

    ``causal``: the latest base epoch stamped at or before the rover epoch (``tolerance_s`` later
    at most, for receivers whose tags carry their clock offset), as a live system has it; the
    corrections of a real-time link are used that way.

    Returns
    -------
    corr_m : (n_rover_records,) correction, NaN where none
    var_m2 : (n_rover_records,) its variance
    matched : (n_rover_epochs,) whether the epoch has a base epoch within ``max_age_s``

    Raises
    ------
    PgnssError
        if no rover epoch has a base epoch within ``max_age_s``.
    """
    corr_b, var_b, _ = base_corrections(base, base_pos_ecef_m, cfg, variance_model, snr_floor_m)
    t_r = gps_seconds(rover.epoch_week, rover.epoch_tow_s)
    t_b = gps_seconds(base.epoch_week, base.epoch_tow_s)
    if causal:
        j = np.searchsorted(t_b, t_r + tolerance_s, "right") - 1
        before = j >= 0
        j = np.clip(j, 0, max(t_b.size - 1, 0))
        age = np.where(before, np.abs(t_r - t_b[j]), np.inf)
    else:
        j = np.clip(np.searchsorted(t_b, t_r), 1, max(t_b.size - 1, 1)) if t_b.size > 1 else np.zeros(t_r.size, int)
        if t_b.size > 1:
            j = np.where(np.abs(t_b[j - 1] - t_r) <= np.abs(t_b[j] - t_r), j - 1, j)
        age = np.abs(t_b[j] - t_r)
    matched = age <= max_age_s
    if not np.any(matched):
        raise PgnssError(f"no base epoch within {max_age_s:.0f} s of any rover epoch "
                         f"(rover {t_r.min():.0f}-{t_r.max():.0f}, base {t_b.min():.0f}-{t_b.max():.0f} "
                         "GPS seconds): are the files from the same day?")
    sats = np.unique(np.concatenate([rover.sat, base.sat]))
    sid_r = np.searchsorted(sats, rover.sat)
    sid_b = np.searchsorted(sats, base.sat)
    key_b = base.epoch.astype(np.int64) * sats.size + sid_b
    order = np.argsort(key_b)
    key_sorted = key_b[order]
    key_r = j[rover.epoch].astype(np.int64) * sats.size + sid_r
    pos_ = np.minimum(np.searchsorted(key_sorted, key_r), key_sorted.size - 1)
    found = (key_sorted[pos_] == key_r) & matched[rover.epoch]
    extra = np.full(rover.pr_m.size, np.nan)
    var_extra = np.zeros(rover.pr_m.size)
    extra[found] = corr_b[order[pos_[found]]]
    var_extra[found] = var_b[order[pos_[found]]]
    return extra, var_extra, matched


def dgnss(rover: CodeObservables, base: CodeObservables, base_pos_ecef_m: np.ndarray,
          cfg: SppConfig, nav: NavData | None = None, x0_ecef_m: np.ndarray | None = None,
          max_age_s: float = 30.0) -> SnapshotSolution:
    """DGNSS solution of every rover epoch.

    Parameters
    ----------
    rover, base : code observables of both receivers (each with its own transmit-time states)
    base_pos_ecef_m : (3,) known base antenna position, ECEF metres
    cfg : solver settings (``iono`` is forced off: it cancels between receivers)
    max_age_s : largest rover-base epoch time difference for a correction to be used

    Raises
    ------
    PgnssError
        if no rover epoch has a base epoch within ``max_age_s``.
    """
    cfg = cfg.model_copy(update={"iono": False})
    extra, var_extra, matched = record_corrections(rover, base, base_pos_ecef_m, cfg, max_age_s)
    n_unmatched = int(np.sum(~matched))
    if n_unmatched:
        log.warning("%d rover epochs have no base epoch within %.0f s; they are unavailable",
                    n_unmatched, max_age_s)
    sol = solve_snapshot(rover, cfg, nav, x0_ecef_m=x0_ecef_m, extra_m=extra,
                         var_extra_m2=var_extra, method="dgnss", fix_status="dgnss")
    no_base = ~matched & ~sol.available
    sol.reason[no_base] = f"no base epoch within {max_age_s:.0f} s"
    return sol
