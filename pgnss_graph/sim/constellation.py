"""GPS and BeiDou constellations from nominal orbital elements, as broadcast records.

The simulated satellites fly exactly the orbits their broadcast records describe (Keplerian, no
harmonic terms), so the ephemeris code that reads ``nav.rnx`` recovers the true orbit; broadcast
*errors* are simulated separately as a signal-in-space range error (``gnss_signals``).

- GPS: 6 planes x 5 satellites, 55 deg, a = 26,559.7 km, small eccentricities.
- BeiDou: 24 MEO (Walker 24/3/1, 55 deg, a = 27,906.1 km), 3 IGSO (55 deg, nodes near 118 E)
  and 5 GEO (58.75, 80, 110.5, 140, 160 E), PRNs as the real system (GEO C01-C05).
Records every 2 h (GPS) and 1 h (BeiDou) cover the scenario with a margin.
"""

from __future__ import annotations

import numpy as np

from ..gnss.constants import (BDT_MINUS_GPST_S, BDT_WEEK_OFFSET, MU_BDS_M3_S2, MU_GPS_M3_S2,
                              OMEGA_E_BDS_RAD_S, OMEGA_E_GPS_RAD_S, SECONDS_PER_WEEK)
from ..gnss.rinex.nav import _FIELDS
from ..gnss.time import normalise

GEO_LONGITUDES_DEG = {1: 140.0, 2: 80.0, 3: 110.5, 4: 160.0, 5: 58.75}
IGSO_PRNS = (6, 7, 8)
IGSO_NODE_LON_DEG = 118.0


def _elements(rng: np.random.Generator, systems: str) -> list[dict]:
    sats = []
    if "G" in systems:
        a = 26_559_700.0
        for plane in range(6):
            for k in range(5):
                prn = plane * 5 + k + 1
                sats.append(dict(sat=f"G{prn:02d}", kind="meo", a=a, e=rng.uniform(0.002, 0.015),
                                 i=np.deg2rad(55.0 + rng.normal(0, 0.5)),
                                 raan=np.deg2rad(60.0 * plane + rng.normal(0, 0.3)),
                                 omega=rng.uniform(-np.pi, np.pi),
                                 u0=np.deg2rad(72.0 * k + 15.0 * plane + rng.normal(0, 2.0))))
    if "C" in systems:
        a = 27_906_100.0
        prns = list(range(19, 31)) + list(range(32, 44))
        for n, prn in enumerate(prns):
            plane, k = divmod(n, 8)
            sats.append(dict(sat=f"C{prn:02d}", kind="meo", a=a, e=rng.uniform(0.0005, 0.003),
                             i=np.deg2rad(55.0), raan=np.deg2rad(120.0 * plane + 10.0),
                             omega=rng.uniform(-np.pi, np.pi),
                             u0=np.deg2rad(45.0 * k + 15.0 * plane)))
        a_geo = (MU_BDS_M3_S2 / OMEGA_E_BDS_RAD_S**2) ** (1.0 / 3.0)
        for j, prn in enumerate(IGSO_PRNS):
            sats.append(dict(sat=f"C{prn:02d}", kind="igso", a=a_geo, e=rng.uniform(0.001, 0.004),
                             i=np.deg2rad(55.0),
                             # Node longitude at the start such that the node is crossed at
                             # IGSO_NODE_LON_DEG (the ground track's figure of eight is centred
                             # there): the satellite is u0 past the node, Earth turned u0 since.
                             raan_lon=np.deg2rad(IGSO_NODE_LON_DEG - 120.0 * j),
                             omega=rng.uniform(-np.pi, np.pi), u0=np.deg2rad(120.0 * j)))
        for prn, lon in GEO_LONGITUDES_DEG.items():
            # Circular: with n = omega_e the GEO formula then gives a fixed point, continuous
            # across records (an eccentric GEO would jump at every record change).
            sats.append(dict(sat=f"C{prn:02d}", kind="geo", a=a_geo, e=0.0, i=0.0,
                             lon=np.deg2rad(lon), omega=0.0, u0=0.0))
    return sats


def broadcast_records(systems: str, start_week: int, start_tow_s: float, duration_s: float,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                         dict[str, np.ndarray]]:
    """Broadcast records covering [start - 2 h, start + duration + 2 h].

    Returns
    -------
    sat : (n,) ids;  toc_week, toc_tow_s : (n,) GPS time of clock (= toe);
    cols : broadcast fields in each system's own conventions (BeiDou toe/week in BDT), ready for
        :func:`pgnss_graph.gnss.rinex.writer.write_nav`.
    """
    elems = _elements(rng, systems)
    t0 = start_week * SECONDS_PER_WEEK + start_tow_s
    bw, _ = normalise(start_week, start_tow_s + BDT_MINUS_GPST_S)
    start_sys_week = {"G": start_week, "C": int(bw)}
    rows = {f: [] for f in _FIELDS}
    sats, tocw, toct = [], [], []
    for el in elems:
        sys_char = el["sat"][0]
        step = 7200.0 if sys_char == "G" else 3600.0
        mu = MU_GPS_M3_S2 if sys_char == "G" else MU_BDS_M3_S2
        we = OMEGA_E_GPS_RAD_S if sys_char == "G" else OMEGA_E_BDS_RAD_S
        n_motion = np.sqrt(mu / el["a"] ** 3)
        af0 = rng.uniform(-4e-4, 4e-4)
        af1 = rng.uniform(-8e-12, 8e-12)
        tgd1 = rng.uniform(-8e-9, 8e-9)
        tgd2 = rng.uniform(-8e-9, 8e-9) if sys_char == "C" else 0.0
        first = np.floor((t0 - 7200.0) / step) * step
        last = t0 + duration_s + 7200.0
        toes = np.arange(first, last + step, step)
        for r, toe_abs in enumerate(toes):
            toe_w, toe_t = normalise(0, toe_abs)
            toe_w, toe_t = int(toe_w), float(toe_t)
            if sys_char == "C":
                sw, st = normalise(toe_w, toe_t + BDT_MINUS_GPST_S)
                sys_week, toe_sow = int(sw) - BDT_WEEK_OFFSET, float(st)
            else:
                sys_week, toe_sow = toe_w, toe_t
            dt_ref = toe_abs - t0
            sys_week_abs = sys_week + (BDT_WEEK_OFFSET if sys_char == "C" else 0)
            # Mean anomaly at toe from the argument of latitude at the reference time.
            m_ref = el["u0"] - el["omega"]
            m0 = m_ref + n_motion * dt_ref
            # Node longitude = Omega0 - we * (seconds of the system's week): keep the orbit
            # continuous across week boundaries of the system's own time scale.
            week_shift = (sys_week_abs - start_sys_week[sys_char]) * SECONDS_PER_WEEK
            if el["kind"] == "geo":
                # BeiDou GEO formula: Omega = Omega0 - we * toe in the inclined frame, which must
                # be 0; the satellite then sits at longitude omega + M0 (mean motion = we).
                # (+ pi with i0 = +5 deg: the -5 deg rotation of the GEO formula then makes the
                # orbit equatorial, and the longitude is omega + M0 - pi.)
                omega0 = we * toe_sow + np.pi
                i0 = np.deg2rad(5.0)
                m0 = el["lon"] - el["omega"] + np.pi
            elif el["kind"] == "igso":
                start_sow = start_tow_s + (BDT_MINUS_GPST_S if sys_char == "C" else 0.0)
                omega0 = el["raan_lon"] + we * start_sow - we * week_shift
                i0 = el["i"]
            else:
                omega0 = el["raan"] - we * week_shift
                i0 = el["i"]
            vals = dict(af0=af0 + af1 * dt_ref, af1=af1, af2=0.0,
                        iode=float(r % 256), crs=0.0, delta_n=0.0, m0=_wrap(m0),
                        cuc=0.0, e=el["e"], cus=0.0, sqrt_a=np.sqrt(el["a"]),
                        toe_sow=toe_sow, cic=0.0, omega0=_wrap(omega0), cis=0.0,
                        i0=i0, crc=0.0, omega=el["omega"], omega_dot=0.0,
                        idot=0.0, l2_codes=1.0 if sys_char == "G" else 0.0, week=float(sys_week),
                        l2p_flag=0.0, accuracy_m=2.0, health=0.0, tgd1_s=tgd1,
                        tgd2_s=tgd2 if sys_char == "C" else float(r % 256),
                        t_trans_sow=max(toe_sow - 3600.0, 0.0), fit_h=4.0 if sys_char == "G" else 0.0,
                        spare1=0.0, spare2=0.0)
            for f in _FIELDS:
                rows[f].append(vals[f])
            sats.append(el["sat"])
            tocw.append(toe_w)
            toct.append(toe_t)
    cols = {f: np.array(v, dtype=float) for f, v in rows.items()}
    return np.array(sats), np.array(tocw, dtype=np.int64), np.array(toct), cols


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)
