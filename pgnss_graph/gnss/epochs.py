"""GNSS measurement epochs for the estimators (graph, UKF): corrected, weighted, time-aligned.

From code observables and a snapshot solution this builds one :class:`GnssEpoch` per receiver
epoch:

- Time alignment: receivers that tag epochs with their clock offset (``x.997 s``) are mapped to
  the nominal grid (the tag rounded to the observation interval, :class:`EpochGrid`) and
  c (tag - nominal) is taken off their pseudoranges, so the receiver clock is continuous across
  epochs. Satellite states are unchanged: transmit time = tag - pr / c is the same before and
  after. Tags far off the grid (irregular 5 Hz spacing) keep their own time.
- Corrections: Klobuchar and Saastamoinen delays at the snapshot position (or the last one
  known), so the factor sees an already corrected pseudorange (DESIGN 7).
- Weights: the Herrera et al. variance model of the snapshot solver (``weighting``).
- Doppler becomes the pseudorange rate -lambda D with its own sigma.
- With a base station, each rover pseudorange also gets its single difference against the
  base correction (``dgnss.base_corrections``), for the double-difference factors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputFileError
from ..frames import ecef_to_geodetic
from .atmosphere import (DEFAULT_KLOBUCHAR_ALPHA, DEFAULT_KLOBUCHAR_BETA, klobuchar_delay_m,
                         saastamoinen_delay_m)
from .constants import C_M_S, F_L1_HZ
from .observables import CodeObservables
from .rinex.nav import NavData
from .spp import SnapshotSolution
from .time import SECONDS_PER_WEEK
from .weighting import herrera_variance_factor, pseudorange_variance_m2


@dataclass
class GnssEpoch:
    """Measurements of one epoch (arrays over its n satellites).

    Attributes
    ----------
    index : epoch number;  t_s : nominal time, continuous GPS seconds
    sat, system : (n,) ids and constellation letters
    pr_m : (n,) pseudorange corrected for atmosphere (and tag offset), metres
    pr_sigma_m : (n,) its standard deviation
    sat_pos_ecef_m, sat_vel_ecef_m_s : (n, 3) satellite state at transmit time
    sat_clk_s, sat_clk_drift_s_s : (n,) satellite clock (incl. group delay) and drift
    rate_m_s, rate_sigma_m_s : (n,) pseudorange rate from Doppler (NaN: none)
    wavelength_m : (n,) carrier wavelength of each signal
    el_rad, az_rad, cn0_dbhz : (n,)
    spp_ecef_m : (3,) snapshot antenna position (NaN when unavailable)
    spp_clock_s : constellation -> receiver clock from the snapshot (tag-aligned), seconds
    sd_m, sd_sigma_m : (n,) rover pseudorange minus base correction (troposphere removed), NaN
        where the base did not see the satellite; only when a base is used
    correction_m : (n,) NLOS excess-path corrections already applied to pr_m (0 by default)
    rec_index : (n,) index of each measurement in the code observables it came from
    """

    index: int
    t_s: float
    sat: np.ndarray
    system: np.ndarray
    pr_m: np.ndarray
    pr_sigma_m: np.ndarray
    sat_pos_ecef_m: np.ndarray
    sat_vel_ecef_m_s: np.ndarray
    sat_clk_s: np.ndarray
    sat_clk_drift_s_s: np.ndarray
    rate_m_s: np.ndarray
    rate_sigma_m_s: np.ndarray
    wavelength_m: np.ndarray
    el_rad: np.ndarray
    az_rad: np.ndarray
    cn0_dbhz: np.ndarray
    spp_ecef_m: np.ndarray
    spp_clock_s: dict[str, float]
    sd_m: np.ndarray | None = None
    sd_sigma_m: np.ndarray | None = None
    correction_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rec_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @property
    def n(self) -> int:
        return int(self.sat.size)

    @classmethod
    def empty(cls, t_s: float, index: int = -1) -> "GnssEpoch":
        """An epoch without measurements at ``t_s``: a state the estimators predict through an
        outage (motion model, odometry, IMU), reported as 'predicted'."""
        z, z3 = np.zeros(0), np.zeros((0, 3))
        return cls(index=index, t_s=float(t_s), sat=np.zeros(0, "<U3"), system=np.zeros(0, "<U1"), pr_m=z,
                   pr_sigma_m=z, sat_pos_ecef_m=z3, sat_vel_ecef_m_s=z3, sat_clk_s=z, sat_clk_drift_s_s=z,
                   rate_m_s=z, rate_sigma_m_s=z, wavelength_m=z, el_rad=z, az_rad=z, cn0_dbhz=z,
                   spp_ecef_m=np.full(3, np.nan), spp_clock_s={}, correction_m=z,
                   rec_index=np.zeros(0, int))


def nominal_interval_s(tags_s: np.ndarray) -> float:
    """The observation interval: the median tag step rounded to 1 ms (0.2 s for x.3999998 tags)."""
    if tags_s.size < 2:
        return 1.0
    d = float(np.median(np.diff(tags_s)))
    return max(round(d, 3), 1e-3)


def causal_intervals_s(tags_s: np.ndarray, header_interval_s: float | None = None,
                       n_steps: int = 10) -> np.ndarray:
    """(n,) the observation interval each epoch is put on a grid with, known at that epoch.

    The header's INTERVAL when the file gives one and the tag steps seen so far agree with it
    (their median at least 3/4 of it: a header saying ``1.000`` over 5 Hz data is wrong);
    else the median of the tag steps seen so far (the first ``n_steps`` of them, then fixed),
    rounded to 10 ms (1 ms below 50 ms); the first epoch, before any step, is rounded to 1 ms.
    A live stream knows no later epoch, so neither does this.
    """
    tags = np.asarray(tags_s, float)
    n = tags.size
    header = (float(header_interval_s) if header_interval_s is not None and np.isfinite(header_interval_s)
              and header_interval_s > 0 else None)
    out = np.full(n, header if header is not None else 1e-3)
    steps = np.diff(tags)
    for i in range(1, n):
        s = steps[: min(i, n_steps)]
        s = s[s > 0]
        if s.size:
            med = _round_interval(float(np.median(s)))
            out[i] = header if header is not None and med >= 0.75 * header else med
    return out


def _round_interval(step_s: float) -> float:
    """A median tag step as an observation interval: to 10 ms from 50 ms up (receivers run at
    1, 2, 5, 10, 20 Hz; clock-offset tags such as ``x.997``/``x.001`` must not make it 1.001 s),
    to 1 ms below."""
    return max(round(step_s, 2) if step_s >= 0.05 else round(step_s, 3), 1e-3)


class EpochGrid:
    """Causal map from receiver time tags to the nominal epoch times of the graph.

    A tag within ``min(10 ms, 5 % of the interval)`` of the grid (a receiver that tags with its
    clock offset, ``x.997``; float noise such as ``x.3999998``) is snapped to it; a tag further
    off (irregular spacing) is snapped to the millisecond within 50 us (its float noise), else
    keeps its own time. So two epochs never share a time and the offset taken off the
    pseudoranges stays a clock offset, never a fraction of the interval. Tags must increase: a
    repeated or earlier tag is an error.

    The offset is computed from the week and time of week, not from continuous GPS seconds: at
    1.4e9 s a float64 resolves only 0.24 us, which is 72 m of pseudorange.

    ``nominal(week, tow)`` takes one epoch at a time (a live stream); ``map(weeks, tows)`` a
    whole file, with identical results.
    """

    def __init__(self, header_interval_s: float | None = None, n_steps: int = 10) -> None:
        self.header = header_interval_s
        self.n_steps = n_steps
        self._week0: int | None = None
        self._tags: list[float] = []
        self._last_tag: float | None = None
        self._last_nominal: float | None = None

    def nominal(self, week: int, tow_s: float) -> tuple[float, float]:
        """(nominal continuous GPS seconds, offset tag - nominal in seconds) of one epoch."""
        if self._week0 is None:
            self._week0 = int(week)
        tag = (int(week) - self._week0) * SECONDS_PER_WEEK + float(tow_s)  # precise to ~1e-10 s
        if self._last_tag is not None and not tag > self._last_tag:
            raise ValueError(f"epoch at week {int(week)} tow {float(tow_s):.7f} s does not come after the "
                             f"previous one: repeated or out-of-order epoch")
        if len(self._tags) <= self.n_steps:
            self._tags.append(tag)
        interval = float(causal_intervals_s(np.array(self._tags), self.header, self.n_steps)[-1])
        nominal = tag
        for grid in (interval, 1e-3):  # the epoch grid, else the millisecond (float noise)
            snapped = float(np.round(tag / grid) * grid)
            if abs(tag - snapped) <= min(0.01, 0.05 * grid) and (
                    self._last_nominal is None or snapped > self._last_nominal):
                nominal = snapped
                break
        self._last_tag, self._last_nominal = tag, nominal
        return self._week0 * SECONDS_PER_WEEK + nominal, tag - nominal

    def map(self, weeks: np.ndarray, tows_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) nominal times (continuous GPS s) and (n,) offsets (s) of consecutive epochs."""
        out = [self.nominal(w, t) for w, t in zip(np.asarray(weeks), np.asarray(tows_s, float))]
        return np.array([o[0] for o in out], float), np.array([o[1] for o in out], float)


def build_epochs(co: CodeObservables, sol: SnapshotSolution, nav: NavData | None,
                 elev_mask_deg: float = 15.0, cn0_mask_dbhz: float = 0.0, sigma0_m: float = 3.0,
                 doppler_sigma_m_s: float = 0.15, base_corr_m: np.ndarray | None = None,
                 base_var_m2: np.ndarray | None = None, interval_s: float | None = None,
                 x0_ecef_m: np.ndarray | None = None,
                 nominal_s: tuple[np.ndarray, np.ndarray] | None = None,
                 first_index: int = 0, first_record: int = 0, variance_model: str = "herrera",
                 snr_floor_m: float = 0.5) -> list[GnssEpoch]:
    """One :class:`GnssEpoch` per receiver epoch (epochs without usable satellites are kept, empty).

    Every epoch is built from its own records and what came before it (causal): the nominal
    times from an :class:`EpochGrid` on ``interval_s`` (the header's INTERVAL), the atmosphere at
    the epoch's snapshot fix, the last earlier one, or ``x0_ecef_m`` before the first fix.
    ``base_corr_m``/``base_var_m2`` are per-rover-record base corrections (NaN: none) from
    :func:`pgnss_graph.gnss.dgnss.record_corrections`. A live stream builds one epoch at a time
    (``navigation.sources.GnssEventBuilder``): it passes the epoch's (nominal time, offset) in ``nominal_s``, its
    last fix as ``x0_ecef_m``, and the numbers of the epochs and records before it.
    ``variance_model``: the pseudoranges' variance, 'herrera' (``sigma0_m^2 * q``, elevation and
    C/N0) or 'snr' (:func:`~pgnss_graph.gnss.weighting.snr_variance_m2` with ``sigma0_m`` at
    45 dB-Hz and ``snr_floor_m``); the Doppler keeps the Herrera scaling either way.
    """
    if nominal_s is not None:
        nominal, offset_s = (np.asarray(a, float) for a in nominal_s)
    else:
        try:
            nominal, offset_s = EpochGrid(interval_s).map(co.epoch_week, co.epoch_tow_s)
        except ValueError as exc:
            raise InputFileError(co.source or "observations", str(exc)) from None
    alpha, beta = DEFAULT_KLOBUCHAR_ALPHA, DEFAULT_KLOBUCHAR_BETA
    if nav is not None and nav.iono:
        alpha, beta = nav.iono.get("GPS", next(iter(nav.iono.values())))
    # Position for the atmosphere: the snapshot solution, or the last one known.
    pos = sol.pos_ecef_m.copy()
    last = None
    for i in range(pos.shape[0]):
        if np.isfinite(pos[i]).all():
            last = pos[i]
        elif last is not None:
            pos[i] = last
    if x0_ecef_m is not None and np.isfinite(x0_ecef_m).all() and np.linalg.norm(x0_ecef_m) > 6e6:
        first_ok = np.nonzero(np.isfinite(pos).all(axis=1))[0]
        pos[: first_ok[0] if first_ok.size else pos.shape[0]] = np.asarray(x0_ecef_m, float)
    lat, lon, hgt = ecef_to_geodetic(np.where(np.isfinite(pos), pos, [[6378137.0, 0, 0]]))
    el, az = sol.rec_el_rad, sol.rec_az_rad
    ok = co.usable & np.isfinite(el) & (el >= np.deg2rad(elev_mask_deg))
    if cn0_mask_dbhz > 0:
        ok &= ~(co.cn0_dbhz < cn0_mask_dbhz)
    ep = co.epoch
    iono = np.zeros(co.pr_m.size)
    trop = np.zeros(co.pr_m.size)
    idx = np.nonzero(ok)[0]
    if idx.size:
        scale = (co.wavelength_m[idx] / (C_M_S / F_L1_HZ)) ** 2
        iono[idx] = scale * klobuchar_delay_m(lat[ep[idx]], lon[ep[idx]], az[idx], el[idx],
                                              co.epoch_tow_s[ep[idx]], alpha, beta)
        trop[idx] = saastamoinen_delay_m(lat[ep[idx]], hgt[ep[idx]], el[idx])
    q = herrera_variance_factor(np.where(np.isfinite(el), el, np.pi / 2), co.cn0_dbhz)
    pr = co.pr_m - C_M_S * offset_s[ep] - iono - trop
    rate = -co.wavelength_m * co.doppler_hz
    rate_sigma = np.clip(doppler_sigma_m_s * np.sqrt(q), doppler_sigma_m_s, 50 * doppler_sigma_m_s)
    pr_var = pseudorange_variance_m2(variance_model, el, co.cn0_dbhz, sigma0_m, snr_floor_m)
    pr_sig = np.sqrt(pr_var)
    sd = sd_sig = None
    if base_corr_m is not None:
        sd = pr + iono - base_corr_m  # the base correction carries the ionosphere: keep it in
        sd_sig = np.sqrt(pr_var + base_var_m2)
    systems = sol.clock_systems
    clk_s = {s: np.where(np.isfinite(sol.clock_m[:, j]), sol.clock_m[:, j] / C_M_S - offset_s, np.nan)
             for j, s in enumerate(systems)}
    starts = np.searchsorted(ep, np.arange(co.n_epochs + 1))
    out = []
    for e in range(co.n_epochs):
        a, b = starts[e], starts[e + 1]
        m = np.nonzero(ok[a:b])[0] + a
        out.append(GnssEpoch(
            index=first_index + e, t_s=float(nominal[e]), sat=co.sat[m], system=co.system[m], pr_m=pr[m],
            pr_sigma_m=pr_sig[m], sat_pos_ecef_m=co.sat_pos_ecef_m[m],
            sat_vel_ecef_m_s=co.sat_vel_ecef_m_s[m], sat_clk_s=co.sat_clk_s[m],
            sat_clk_drift_s_s=co.sat_clk_drift_s_s[m], rate_m_s=rate[m], rate_sigma_m_s=rate_sigma[m],
            wavelength_m=co.wavelength_m[m],
            el_rad=el[m], az_rad=az[m], cn0_dbhz=co.cn0_dbhz[m],
            spp_ecef_m=sol.pos_ecef_m[e].copy(),
            spp_clock_s={s: float(clk_s[s][e]) for s in systems},
            sd_m=None if sd is None else sd[m], sd_sigma_m=None if sd_sig is None else sd_sig[m],
            correction_m=np.zeros(m.size), rec_index=first_record + m))
    return out


def apply_corrections(epochs: list[GnssEpoch], excess_m: np.ndarray, extra_var_m2: np.ndarray) -> list[GnssEpoch]:
    """Epochs with per-record NLOS corrections applied: pr - excess, variance + extra; records
    with infinite extra variance are dropped. ``excess_m``/``extra_var_m2`` are indexed like the
    code observables the epochs came from."""
    return [correct_epoch(e, excess_m[e.rec_index], extra_var_m2[e.rec_index]) for e in epochs]


def correct_epoch(e: GnssEpoch, excess_m: np.ndarray, extra_var_m2: np.ndarray) -> GnssEpoch:
    """One epoch with corrections (n,) per satellite of the epoch (see :func:`apply_corrections`)."""
    import dataclasses

    ex, var = np.asarray(excess_m, float), np.asarray(extra_var_m2, float)
    keep = np.isfinite(var)
    arrays = {}
    for f in dataclasses.fields(e):
        v = getattr(e, f.name)
        if isinstance(v, np.ndarray) and v.shape[:1] == (e.n,) and f.name != "spp_ecef_m":
            arrays[f.name] = v[keep]
    ne = dataclasses.replace(e, **arrays)
    ne.pr_m = ne.pr_m - ex[keep]
    ne.pr_sigma_m = np.sqrt(ne.pr_sigma_m**2 + var[keep])
    if ne.sd_m is not None:
        ne.sd_m = ne.sd_m - ex[keep]
        ne.sd_sigma_m = np.sqrt(ne.sd_sigma_m**2 + var[keep])
    ne.correction_m = ne.correction_m + ex[keep]
    return ne
