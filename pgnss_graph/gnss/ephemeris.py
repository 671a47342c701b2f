"""Broadcast ephemerides -> satellite position, velocity and clock (vectorised).

Models
------
- GPS / QZSS: IS-GPS-200 Table 20-IV Keplerian propagation with harmonic corrections.
- Galileo: the same formulas with Galileo's gravitational constant (OS SIS ICD 5.1.1).
- BeiDou MEO/IGSO: the same formulas with CGCS2000 constants; BeiDou GEO (C01-C05, C59-C63):
  orbit computed in an inertial-like frame, then rotated by -5 degrees about X and by the Earth
  rotation since toe (BeiDou ICD B1I 5.2.4.12).
- Clock: ``dts = af0 + af1 dt + af2 dt^2 + dtr`` with the relativistic term
  ``dtr = -2 sqrt(mu A) e sin(E) / c^2``. Group delays are *not* included here: they depend on
  the signal and are applied by :func:`group_delay_s`.

Positions are ECEF at the time given (the transmit time when called through
:func:`satellite_states`), without any Earth-rotation correction: the Sagnac term belongs to the
range model (``geometry.geometric_range_m``), as in RTKLIB and GTSAM's ``PseudorangeFactor``.

Ephemeris selection: for each (satellite, time), the record with the nearest toe within the
system's maximum age (``constants.MAX_EPH_AGE_S``); the newer one on a tie. If that record flags
the satellite unhealthy, the satellite is not used (status ``UNHEALTHY``). For Galileo, I/NAV records are preferred
(their clock refers to the E1/E5b pair used with E1 single-frequency ranging).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import (C_M_S, F_L1_HZ, FREQ_HZ, MAX_EPH_AGE_S, MU_BDS_M3_S2, MU_GAL_M3_S2,
                        MU_GPS_M3_S2, OMEGA_E_BDS_RAD_S, OMEGA_E_GPS_RAD_S)
from .rinex.nav import KeplerEphemerides, NavData
from .time import time_diff_s

# Why a record could not give a state.
OK, NO_EPHEMERIS, UNHEALTHY, UNSUPPORTED_SYSTEM = 0, 1, 2, 3
REASONS = {OK: "ok", NO_EPHEMERIS: "no ephemeris within its validity",
           UNHEALTHY: "only unhealthy ephemerides", UNSUPPORTED_SYSTEM: "system not supported"}

_SIN_M5 = np.sin(np.deg2rad(-5.0))
_COS_M5 = np.cos(np.deg2rad(-5.0))


@dataclass
class SatStates:
    """Satellite states for a set of (satellite, time) queries, one row per query.

    Attributes
    ----------
    pos_ecef_m : (n, 3) position, ECEF at the query time, metres
    vel_ecef_m_s : (n, 3) velocity in ECEF, m/s
    clk_s : (n,) clock offset incl. relativistic term, excl. group delay, seconds
    clk_drift_s_s : (n,) clock drift, s/s
    eph_index : (n,) index into the ephemeris set used, -1 where none
    status : (n,) OK, NO_EPHEMERIS, UNHEALTHY or UNSUPPORTED_SYSTEM
    tx_week, tx_tow_s : (n,) the time the state refers to (GPS time)
    """

    pos_ecef_m: np.ndarray
    vel_ecef_m_s: np.ndarray
    clk_s: np.ndarray
    clk_drift_s_s: np.ndarray
    eph_index: np.ndarray
    status: np.ndarray
    tx_week: np.ndarray
    tx_tow_s: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        return self.status == OK


def _healthy(eph: KeplerEphemerides) -> np.ndarray:
    sys = eph.system
    h = eph.health.astype(np.int64)
    ok = h == 0
    gal = sys == "E"
    if np.any(gal):
        # Galileo health bits: 0 E1B DVS, 1-2 E1B HS, 3 E5a DVS, 4-5 E5a HS (RINEX 3 A8).
        fnav = _galileo_fnav(eph)
        e1_bits = np.where(fnav, (h >> 3) & 0b111, h & 0b111)
        ok = np.where(gal, e1_bits == 0, ok)
    return ok


def _galileo_fnav(eph: KeplerEphemerides) -> np.ndarray:
    # Galileo records carry 'data sources' in the slot GPS uses for L2 codes; bit 1 = F/NAV.
    return (eph.system == "E") & ((eph.l2_codes.astype(np.int64) & 0b010) != 0)


def select_ephemeris(eph: KeplerEphemerides, sat: np.ndarray, week: np.ndarray,
                     tow_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pick one ephemeris per query.

    Parameters
    ----------
    eph : ephemeris set
    sat : (n,) satellite ids
    week, tow_s : (n,) query times (GPS time)

    Returns
    -------
    index : (n,) record index, -1 where none
    status : (n,) OK / NO_EPHEMERIS / UNHEALTHY / UNSUPPORTED_SYSTEM
    """
    sat = np.asarray(sat)
    n = sat.size
    week = np.broadcast_to(np.asarray(week, np.int64), (n,))
    tow_s = np.broadcast_to(np.asarray(tow_s, np.float64), (n,))
    index = np.full(n, -1, dtype=np.int64)
    status = np.full(n, NO_EPHEMERIS, dtype=np.int8)
    sys = sat.astype("<U1")
    status[~np.isin(sys, list(MAX_EPH_AGE_S))] = UNSUPPORTED_SYSTEM
    if len(eph) == 0 or n == 0:
        return index, status
    healthy = _healthy(eph)
    fnav = _galileo_fnav(eph)
    order = np.argsort(eph.sat, kind="stable")
    eph_sats_sorted = eph.sat[order]
    uniq, q_inv = np.unique(sat, return_inverse=True)
    for u_i, s in enumerate(uniq):
        if s[0] not in MAX_EPH_AGE_S:
            continue
        lo, hi = np.searchsorted(eph_sats_sorted, s, "left"), np.searchsorted(eph_sats_sorted, s, "right")
        if lo == hi:
            continue
        cand = order[lo:hi]
        q = np.nonzero(q_inv == u_i)[0]
        good = cand
        if s[0] == "E" and np.any(~fnav[good]):
            good = good[~fnav[good]]
        # Latest toe first, so that on a tie (query half-way between two toes) the newer
        # record wins, as in RTKLIB's seleph.
        good = good[np.lexsort((eph.toe_tow_s[good], eph.toe_week[good]))[::-1]]
        dt = np.abs(time_diff_s(week[q, None], tow_s[q, None], eph.toe_week[good][None, :],
                                eph.toe_tow_s[good][None, :]))
        best = np.argmin(dt, axis=1)
        ok = dt[np.arange(q.size), best] <= MAX_EPH_AGE_S[s[0]]
        chosen = good[best]
        # The nearest record says whether the satellite is healthy now; an older healthy
        # record must not override a current 'unhealthy' flag.
        index[q[ok]] = chosen[ok]
        status[q[ok]] = np.where(healthy[chosen[ok]], OK, UNHEALTHY)
    return index, status


def _constants(sys: np.ndarray, prn: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mu = np.where(sys == "E", MU_GAL_M3_S2, np.where(sys == "C", MU_BDS_M3_S2, MU_GPS_M3_S2))
    omega_e = np.where(sys == "C", OMEGA_E_BDS_RAD_S, OMEGA_E_GPS_RAD_S)
    geo = (sys == "C") & ((prn <= 5) | (prn >= 59))
    return mu, omega_e, geo


def kepler_position(eph: KeplerEphemerides, idx: np.ndarray, week: np.ndarray,
                    tow_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (n, 3) ECEF metres and relativistic clock term (n,) seconds at the given times.

    ``idx`` must be valid record indices (>= 0).
    """
    idx = np.asarray(idx, np.int64)
    c = {k: v[idx] for k, v in eph.cols.items()}
    sys = eph.sat[idx].astype("<U1")
    prn = eph.prn_num[idx]
    mu, omega_e, geo = _constants(sys, prn)
    tk = time_diff_s(week, tow_s, eph.toe_week[idx], eph.toe_tow_s[idx])
    a = c["sqrt_a"] ** 2
    e = c["e"]
    n = np.sqrt(mu / a**3) + c["delta_n"]
    m = c["m0"] + n * tk
    ecc_anom = m.copy()
    for _ in range(30):
        f = ecc_anom - e * np.sin(ecc_anom) - m
        step = f / (1.0 - e * np.cos(ecc_anom))
        ecc_anom -= step
        if np.all(np.abs(step) < 1e-14):
            break
    sin_e, cos_e = np.sin(ecc_anom), np.cos(ecc_anom)
    nu = np.arctan2(np.sqrt(1.0 - e * e) * sin_e, cos_e - e)
    phi = nu + c["omega"]
    s2, c2 = np.sin(2 * phi), np.cos(2 * phi)
    u = phi + c["cus"] * s2 + c["cuc"] * c2
    r = a * (1.0 - e * cos_e) + c["crs"] * s2 + c["crc"] * c2
    inc = c["i0"] + c["idot"] * tk + c["cis"] * s2 + c["cic"] * c2
    x, y = r * np.cos(u), r * np.sin(u)
    cos_i, sin_i = np.cos(inc), np.sin(inc)
    pos = np.empty((idx.size, 3))
    # MEO/IGSO and GPS/Galileo/QZSS
    big_omega = c["omega0"] + (c["omega_dot"] - omega_e) * tk - omega_e * c["toe_sow"]
    co, so = np.cos(big_omega), np.sin(big_omega)
    pos[:, 0] = x * co - y * cos_i * so
    pos[:, 1] = x * so + y * cos_i * co
    pos[:, 2] = y * sin_i
    if np.any(geo):
        g = geo
        om = c["omega0"][g] + c["omega_dot"][g] * tk[g] - omega_e[g] * c["toe_sow"][g]
        cog, sog = np.cos(om), np.sin(om)
        xg = x[g] * cog - y[g] * cos_i[g] * sog
        yg = x[g] * sog + y[g] * cos_i[g] * cog
        zg = y[g] * sin_i[g]
        sino, coso = np.sin(omega_e[g] * tk[g]), np.cos(omega_e[g] * tk[g])
        pos[g, 0] = xg * coso + yg * sino * _COS_M5 + zg * sino * _SIN_M5
        pos[g, 1] = -xg * sino + yg * coso * _COS_M5 + zg * coso * _SIN_M5
        pos[g, 2] = -yg * _SIN_M5 + zg * _COS_M5
    dtr = -2.0 * np.sqrt(mu * a) * e * sin_e / C_M_S**2
    return pos, dtr


def clock_polynomial_s(eph: KeplerEphemerides, idx: np.ndarray, week: np.ndarray,
                       tow_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clock polynomial offset (s) and drift (s/s), without relativistic term or group delay."""
    dt = time_diff_s(week, tow_s, eph.toc_week[idx], eph.toc_tow_s[idx])
    af0, af1, af2 = eph.af0[idx], eph.af1[idx], eph.af2[idx]
    return af0 + af1 * dt + af2 * dt * dt, af1 + 2.0 * af2 * dt


def satellite_states(nav: NavData | KeplerEphemerides, sat: np.ndarray, week: np.ndarray,
                     tow_s: np.ndarray, index: np.ndarray | None = None) -> SatStates:
    """Satellite position, velocity and clock at the given GPS times.

    Parameters
    ----------
    nav : navigation data (or its ephemerides)
    sat : (n,) satellite ids
    week, tow_s : (n,) times of interest (GPS time; pass the transmit time for ranging)
    index : (n,) ephemeris indices to use; selected by :func:`select_ephemeris` when None

    Returns
    -------
    SatStates; rows whose status is not OK hold NaN.
    """
    eph = nav.eph if isinstance(nav, NavData) else nav
    sat = np.asarray(sat)
    n = sat.size
    week = np.broadcast_to(np.asarray(week, np.int64), (n,)).copy()
    tow_s = np.broadcast_to(np.asarray(tow_s, np.float64), (n,)).copy()
    if index is None:
        index, status = select_ephemeris(eph, sat, week, tow_s)
    else:
        index = np.asarray(index, np.int64)
        status = np.where(index >= 0, OK, NO_EPHEMERIS).astype(np.int8)
    pos = np.full((n, 3), np.nan)
    vel = np.full((n, 3), np.nan)
    clk = np.full(n, np.nan)
    drift = np.full(n, np.nan)
    ok = status == OK
    if np.any(ok):
        i = index[ok]
        w, t = week[ok], tow_s[ok]
        h = 1e-3  # central difference step for velocity and relativistic-term rate, seconds
        m = i.size
        p_all, dtr_all = kepler_position(eph, np.concatenate([i, i, i]), np.concatenate([w, w, w]),
                                         np.concatenate([t, t - h, t + h]))
        pos[ok] = p_all[:m]
        vel[ok] = (p_all[2 * m:] - p_all[m:2 * m]) / (2 * h)
        poly, poly_rate = clock_polynomial_s(eph, i, w, t)
        clk[ok] = poly + dtr_all[:m]
        drift[ok] = poly_rate + (dtr_all[2 * m:] - dtr_all[m:2 * m]) / (2 * h)
    return SatStates(pos, vel, clk, drift, index, status, week, tow_s)


def transmit_states(nav: NavData, sat: np.ndarray, rx_week: np.ndarray, rx_tow_s: np.ndarray,
                    pr_m: np.ndarray) -> SatStates:
    """Satellite states at signal transmit time, from receiver time tags and pseudoranges.

    ``t_tx = t_rx - pr / c - dts(t_tx)``: the pseudorange already contains the receiver clock
    offset, so this is exact in the receiver time scale up to the satellite clock, which is
    evaluated once at the approximate transmit time (dts changes by < 1e-12 s over its own size).
    Ephemerides are selected at the transmit time.
    """
    eph = nav.eph
    sat = np.asarray(sat)
    n = sat.size
    rx_week = np.broadcast_to(np.asarray(rx_week, np.int64), (n,))
    tow = np.asarray(rx_tow_s, np.float64) - np.asarray(pr_m, np.float64) / C_M_S
    index, status = select_ephemeris(eph, sat, rx_week, tow)
    ok = status == OK
    if np.any(ok):
        poly, _ = clock_polynomial_s(eph, index[ok], rx_week[ok], tow[ok])
        tow = tow.copy()
        tow[ok] -= poly
    st = satellite_states(eph, sat, rx_week, tow, index=np.where(ok, index, -1))
    st.status = np.where(ok, st.status, status).astype(np.int8)
    return st


def signal_band(signal: np.ndarray) -> np.ndarray:
    """(n,) band digit of RINEX 3 codes ('C1C' -> '1'); '1' for empty codes."""
    sig = np.asarray(signal, dtype="<U3")
    if sig.size == 0:
        return np.zeros(0, "<U1")
    chars = sig.view("<U1").reshape(-1, 3)
    return np.where(chars[:, 1] == "", "1", chars[:, 1])


def carrier_frequency_hz(system: np.ndarray, band: np.ndarray) -> np.ndarray:
    """(n,) carrier frequency of (system letter, band digit) pairs; L1 where unknown."""
    out = np.full(np.shape(system), F_L1_HZ)
    for (s, b), f in FREQ_HZ.items():
        out[(system == s) & (band == b)] = f
    return out


def group_delay_s(eph: KeplerEphemerides, idx: np.ndarray, signal: np.ndarray) -> np.ndarray:
    """Broadcast group delay to subtract from the satellite clock for a signal.

    Parameters
    ----------
    eph : ephemerides
    idx : (n,) ephemeris indices (>= 0 where valid; others give NaN)
    signal : (n,) RINEX 3 pseudorange codes ('C1C', 'C2I', ...) of the satellites' systems

    Returns
    -------
    (n,) seconds; the satellite clock for this signal is ``clk_s - group_delay_s``.

    GPS/QZSS: TGD scaled by (f_L1/f)^2 (IS-GPS-200 20.3.3.3.3.2). Galileo: BGD(E1,E5b) for
    I/NAV or BGD(E1,E5a) for F/NAV, scaled the same way. BeiDou: TGD1 for B1I, TGD2 for B2I,
    0 for B3I (B3I is the clock reference).
    """
    idx = np.asarray(idx, np.int64)
    signal = np.asarray(signal)
    out = np.full(idx.size, np.nan)
    v = idx >= 0
    if not np.any(v):
        return out
    i = idx[v]
    sys = eph.sat[i].astype("<U1")
    band = signal_band(signal[v])
    tgd1, tgd2 = eph.tgd1_s[i], eph.tgd2_s[i]
    gamma = (F_L1_HZ / carrier_frequency_hz(sys, band)) ** 2
    res = np.zeros(i.size)
    gps = (sys == "G") | (sys == "J")
    res[gps] = gamma[gps] * tgd1[gps]
    gal = sys == "E"
    fnav = (eph.l2_codes[i].astype(np.int64) & 0b010) != 0
    res[gal] = gamma[gal] * np.where(fnav[gal], tgd1[gal], tgd2[gal])
    bds = sys == "C"
    res[bds & (band == "2")] = tgd1[bds & (band == "2")]
    res[bds & (band == "7")] = tgd2[bds & (band == "7")]
    out[v] = res
    return out
