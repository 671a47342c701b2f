"""Single-frequency code observables with satellite states: the input every solver shares.

For each (epoch, satellite) record the primary signal of its system is chosen by priority
(GPS/QZSS L1 C/A, Galileo E1, BeiDou B1I by default), and the satellite state is computed at that
signal's own transmit time. Records that cannot be used keep a reason code, so that every epoch's
availability can be explained.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import C_M_S
from .ephemeris import (NO_EPHEMERIS, OK, REASONS, UNHEALTHY, UNSUPPORTED_SYSTEM,
                        carrier_frequency_hz, group_delay_s, signal_band, transmit_states)
from .rinex.nav import NavData
from .rinex.obs import Observations

SYSTEM_EXCLUDED, NO_SIGNAL, BAD_PSEUDORANGE = 4, 5, 6
RECORD_REASONS = dict(REASONS)
RECORD_REASONS.update({SYSTEM_EXCLUDED: "system not selected", NO_SIGNAL: "no pseudorange on the "
                       "selected signals", BAD_PSEUDORANGE: "pseudorange out of range"})

DEFAULT_SIGNALS: dict[str, tuple[str, ...]] = {
    "G": ("C1C", "C1W", "C1X", "C1P"),
    "E": ("C1C", "C1X", "C1B"),
    "C": ("C2I", "C2X", "C2Q"),
    "J": ("C1C", "C1X"),
}


@dataclass
class CodeObservables:
    """Per-record code observables of one receiver (long form, sorted by epoch).

    Attributes
    ----------
    epoch : (n,) index into ``epoch_week``/``epoch_tow_s``
    sat, system, signal : (n,) satellite id, system letter, RINEX code of the pseudorange used
    pr_m : (n,) pseudorange, metres
    cn0_dbhz : (n,) carrier-to-noise density, dB-Hz (NaN if not observed)
    doppler_hz : (n,) Doppler, Hz (NaN if not observed; positive when approaching)
    wavelength_m : (n,) carrier wavelength of the signal
    sat_pos_ecef_m, sat_vel_ecef_m_s : (n, 3) satellite state at transmit time (ECEF of that time)
    sat_clk_s : (n,) satellite clock for this signal (incl. relativistic term and group delay), s
    sat_clk_drift_s_s : (n,) satellite clock drift, s/s
    status : (n,) 0 when usable, else a key of ``RECORD_REASONS``
    epoch_week, epoch_tow_s : (n_epochs,) receiver time tags
    """

    epoch: np.ndarray
    sat: np.ndarray
    system: np.ndarray
    signal: np.ndarray
    pr_m: np.ndarray
    cn0_dbhz: np.ndarray
    doppler_hz: np.ndarray
    wavelength_m: np.ndarray
    sat_pos_ecef_m: np.ndarray
    sat_vel_ecef_m_s: np.ndarray
    sat_clk_s: np.ndarray
    sat_clk_drift_s_s: np.ndarray
    status: np.ndarray
    epoch_week: np.ndarray
    epoch_tow_s: np.ndarray
    source: str = ""

    @property
    def n_epochs(self) -> int:
        return int(self.epoch_tow_s.size)

    @property
    def usable(self) -> np.ndarray:
        return self.status == OK

    def systems(self) -> list[str]:
        """Systems with at least one usable record, in a fixed order (G, E, C, J)."""
        present = set(np.unique(self.system[self.usable]).tolist())
        return [s for s in "GECJ" if s in present]

    def subset(self, mask: np.ndarray) -> "CodeObservables":
        """Records where ``mask`` is True (epochs arrays unchanged)."""
        fields = {k: (v[mask] if isinstance(v, np.ndarray) and k not in ("epoch_week", "epoch_tow_s")
                      else v) for k, v in self.__dict__.items()}
        return CodeObservables(**fields)


def code_observables(obs: Observations, nav: NavData, systems: str | tuple[str, ...] = "GECJ",
                     signals: dict[str, tuple[str, ...]] | None = None) -> CodeObservables:
    """Choose one pseudorange per record and compute satellite states at its transmit time.

    Parameters
    ----------
    obs : observations of one receiver
    nav : broadcast ephemerides
    systems : systems to use (letters, e.g. "GC")
    signals : per system, pseudorange codes in order of preference (``DEFAULT_SIGNALS``)
    """
    sig = dict(DEFAULT_SIGNALS)
    if signals:
        sig.update(signals)
    n = obs.n_records
    sysarr = obs.rec_system
    pr = np.full(n, np.nan)
    chosen = np.full(n, "", dtype="<U3")
    for s, codes in sig.items():
        in_sys = sysarr == s
        if not np.any(in_sys):
            continue
        for code in codes:
            v = obs.values.get(code)
            if v is None:
                continue
            take = in_sys & np.isnan(pr) & np.isfinite(v) & (v != 0.0)
            pr[take] = v[take]
            chosen[take] = code
    cn0 = np.full(n, np.nan)
    dop = np.full(n, np.nan)
    for code in np.unique(chosen[chosen != ""]):
        m = chosen == code
        s_code, d_code = "S" + code[1:], "D" + code[1:]
        if s_code in obs.values:
            cn0[m] = obs.values[s_code][m]
        if d_code in obs.values:
            dop[m] = obs.values[d_code][m]
    lam = C_M_S / carrier_frequency_hz(sysarr, signal_band(chosen))
    cn0 = np.where(cn0 > 0, cn0, np.nan)

    status = np.full(n, OK, dtype=np.int8)
    status[~np.isin(sysarr, list(sig))] = UNSUPPORTED_SYSTEM
    status[(status == OK) & ~np.isin(sysarr, list(systems))] = SYSTEM_EXCLUDED
    status[(status == OK) & np.isnan(pr)] = NO_SIGNAL
    status[(status == OK) & ((pr < 1.0e7) | (pr > 6.0e7))] = BAD_PSEUDORANGE

    pos = np.full((n, 3), np.nan)
    vel = np.full((n, 3), np.nan)
    clk = np.full(n, np.nan)
    drift = np.full(n, np.nan)
    try_ = status == OK
    if np.any(try_):
        ep = obs.rec_epoch[try_]
        st = transmit_states(nav, obs.rec_sat[try_], obs.epoch_week[ep], obs.epoch_tow_s[ep], pr[try_])
        tgd = group_delay_s(nav.eph, np.where(st.valid, st.eph_index, -1), chosen[try_])
        pos[try_] = st.pos_ecef_m
        vel[try_] = st.vel_ecef_m_s
        clk[try_] = st.clk_s - tgd
        drift[try_] = st.clk_drift_s_s
        sub = status[try_]
        sub[st.status != OK] = st.status[st.status != OK]
        status[try_] = sub
    return CodeObservables(
        epoch=obs.rec_epoch.copy(), sat=obs.rec_sat.copy(), system=sysarr, signal=chosen,
        pr_m=pr, cn0_dbhz=cn0, doppler_hz=dop, wavelength_m=lam, sat_pos_ecef_m=pos,
        sat_vel_ecef_m_s=vel, sat_clk_s=clk, sat_clk_drift_s_s=drift, status=status,
        epoch_week=obs.epoch_week.copy(), epoch_tow_s=obs.epoch_tow_s.copy(), source=str(obs.path))


def missing_ephemeris_summary(co: CodeObservables) -> dict[str, str]:
    """Satellites tracked but never usable, with the reason (for one log line per satellite)."""
    out: dict[str, str] = {}
    for s in np.unique(co.sat):
        m = co.sat == s
        st = co.status[m]
        if np.all(st != OK) and np.any(np.isin(st, (NO_EPHEMERIS, UNHEALTHY))):
            vals, counts = np.unique(st, return_counts=True)
            out[str(s)] = RECORD_REASONS[int(vals[np.argmax(counts)])]
    return out
