"""Broadcast orbits and clocks against RTKLIB's eph2pos (an independent C implementation)."""

import numpy as np
import pytest

from pgnss_graph.gnss.constants import C_M_S
from pgnss_graph.gnss.ephemeris import (NO_EPHEMERIS, OK, UNHEALTHY, satellite_states,
                                        select_ephemeris, transmit_states)
from pgnss_graph.gnss.geometry import geometric_range_m
from pgnss_graph.gnss.rinex import read_navs
from pgnss_graph.gnss.time import time_diff_s
from tests.conftest import data_path

NAV_SETS = {
    "tst": [("hk-tst-20190428", "hksc1180.19n"), ("hk-tst-20190428", "hksc1180.19b")],
    "klt": [("hk-klt-20210610", "hksc1610.nav")],
    "japan": [("japan-static-2024", "base.nav")],
    "gsi": [("gsi-static-2005", "07590920.05n")],
}


def _rtklib_eph_positions(paths, nav):
    """For every record of ours, RTKLIB's position/clock from the matching RTKLIB eph_t."""
    p = pytest.importorskip("pyrtklib")
    obs, rnav, sta = p.obs_t(), p.nav_t(), p.sta_t()
    for f in paths:
        p.readrnx(str(f), 1, "", obs, rnav, sta)
    by_key = {}
    for i in range(rnav.n):
        e = rnav.eph[i]
        sid = p.Arr1Dchar(8)
        p.satno2id(e.sat, sid)
        w = p.Arr1Dint(1)
        toe = p.time2gpst(e.toe, w)
        by_key.setdefault((sid[0], int(w[0]), round(toe, 1)), []).append(e)
    return p, by_key


@pytest.mark.realdata
@pytest.mark.parametrize("name", list(NAV_SETS))
def test_orbits_and_clocks_match_rtklib(name):
    paths = [data_path(*rel) for rel in NAV_SETS[name]]
    nav = read_navs(paths)
    p, by_key = _rtklib_eph_positions(paths, nav)
    eph = nav.eph
    n_checked = 0
    systems = set()
    for i in range(len(eph)):
        key = (str(eph.sat[i]), int(eph.toe_week[i]), round(float(eph.toe_tow_s[i]), 1))
        cands = by_key.get(key)
        if not cands:
            continue
        cands = [e for e in cands if abs(e.f0 - eph.af0[i]) < 1e-15]
        if not cands:
            continue
        e = cands[0]
        for dt in (-3000.0, 0.0, 1234.5, 3600.0):
            week, tow = int(eph.toe_week[i]), float(eph.toe_tow_s[i]) + dt
            st = satellite_states(eph, np.array([eph.sat[i]]), week, tow, index=np.array([i]))
            rs, dts, var = p.Arr1Ddouble(6), p.Arr1Ddouble(2), p.Arr1Ddouble(1)
            p.eph2pos(p.gpst2time(week, tow), e, rs, dts, var)
            ref = np.array([rs[0], rs[1], rs[2]])
            assert np.linalg.norm(st.pos_ecef_m[0] - ref) < 0.01, (eph.sat[i], dt)
            assert abs(st.clk_s[0] - dts[0]) * C_M_S < 0.01, (eph.sat[i], dt)
            n_checked += 1
        systems.add(str(eph.sat[i])[0])
    assert n_checked >= 100
    expected = {"tst": {"G", "C"}, "klt": {"G", "C", "E"}, "japan": {"G", "C", "E", "J"}, "gsi": {"G"}}
    assert expected[name] <= systems


@pytest.mark.realdata
def test_beidou_geo_igso_meo_all_covered():
    paths = [data_path(*rel) for rel in NAV_SETS["tst"]]
    nav = read_navs(paths)
    prns = {int(s[1:]) for s in nav.eph.sat if s[0] == "C"}
    assert {1, 2, 3, 4} <= prns  # GEO
    assert any(6 <= q <= 10 for q in prns) and any(11 <= q <= 14 for q in prns)  # IGSO, MEO


@pytest.mark.realdata
def test_velocity_is_the_derivative_of_position():
    nav = read_navs([data_path(*rel) for rel in NAV_SETS["klt"]])
    sats = np.unique(nav.eph.sat)
    week, tow = 2161, 358600.0
    st0 = satellite_states(nav, sats, week, tow - 0.5)
    st1 = satellite_states(nav, sats, week, tow + 0.5)
    st = satellite_states(nav, sats, week, tow)
    ok = st.valid & st0.valid & st1.valid & (st0.eph_index == st1.eph_index)
    fd = st1.pos_ecef_m[ok] - st0.pos_ecef_m[ok]
    assert np.max(np.linalg.norm(st.vel_ecef_m_s[ok] - fd, axis=1)) < 1e-3
    assert np.all(np.abs(st.clk_drift_s_s[ok] - (st1.clk_s[ok] - st0.clk_s[ok])) < 1e-13)


@pytest.mark.realdata
def test_selection_nearest_toe_and_health():
    nav = read_navs([data_path(*rel) for rel in NAV_SETS["tst"]])
    eph = nav.eph
    # C05 is flagged unhealthy in its current records on that day.
    idx, status = select_ephemeris(eph, np.array(["C05"]), 2051, 46800.0)
    assert status[0] == UNHEALTHY and eph.health[idx[0]] != 0
    # G04 has no ephemeris at all.
    idx, status = select_ephemeris(eph, np.array(["G04"]), 2051, 46800.0)
    assert status[0] == NO_EPHEMERIS and idx[0] == -1
    # A satellite at a time between two toes gets the nearest; on a tie, the newer.
    g = np.nonzero(eph.sat == "G05")[0]
    toes = np.sort(eph.toe_tow_s[g])
    mid = 0.5 * (toes[0] + toes[1])
    idx, status = select_ephemeris(eph, np.array(["G05", "G05"]), 2051, np.array([mid - 1, mid]))
    assert status.tolist() == [OK, OK]
    assert eph.toe_tow_s[idx[0]] == toes[0] and eph.toe_tow_s[idx[1]] == toes[1]
    # Far outside any ephemeris validity.
    idx, status = select_ephemeris(eph, np.array(["G05"]), 2052, 300000.0)
    assert status[0] == NO_EPHEMERIS


@pytest.mark.realdata
def test_transmit_time_is_consistent_with_the_pseudorange():
    """Signal flight time from the states equals the time the pseudorange implies."""
    nav = read_navs([data_path(*rel) for rel in NAV_SETS["klt"]])
    rx = np.array([-2414266.9197, 5386768.9868, 2407460.0314])
    t_rx = 358600.0
    all_sats = np.unique(nav.eph.sat)
    ok = satellite_states(nav, all_sats, 2161, t_rx).valid
    sats = np.array([next(s for s in all_sats[ok] if s[0] == k) for k in "GEC"] + ["C01"])
    # Make exact pseudoranges for a receiver with zero clock error.
    pr = np.full(sats.size, 2.2e7)
    for _ in range(5):
        st = transmit_states(nav, sats, 2161, t_rx, pr)
        rng, _ = geometric_range_m(st.pos_ecef_m, rx)
        pr = rng - C_M_S * st.clk_s
    st = transmit_states(nav, sats, 2161, t_rx, pr)
    assert np.all(st.valid)
    flight = time_diff_s(2161, t_rx, st.tx_week, st.tx_tow_s)
    rng, _ = geometric_range_m(st.pos_ecef_m, rx)
    assert np.allclose(flight * C_M_S, rng, atol=1e-3)
