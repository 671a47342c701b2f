"""Klobuchar and Saastamoinen against RTKLIB's ionmodel/tropmodel."""

import numpy as np
import pytest

from pgnss_graph.gnss.atmosphere import (DEFAULT_KLOBUCHAR_ALPHA, DEFAULT_KLOBUCHAR_BETA,
                                         klobuchar_delay_m, saastamoinen_delay_m)

CASES = [(22.3, 114.2, 30.0, 10.0, 0.0, 46800.0), (35.1, 137.0, 210.0, 45.0, 50.0, 116400.0),
         (-33.9, 18.4, 95.0, 85.0, 1200.0, 3000.0), (60.2, 24.9, 300.0, 12.0, 20.0, 80000.0),
         (0.0, -70.0, 180.0, 5.0, 3000.0, 50400.0)]


@pytest.mark.parametrize("lat, lon, az, el, h, tow", CASES)
def test_klobuchar_matches_rtklib(lat, lon, az, el, h, tow):
    p = pytest.importorskip("pyrtklib")
    ion = p.Arr1Ddouble(8)
    for k in range(4):
        ion[k] = DEFAULT_KLOBUCHAR_ALPHA[k]
        ion[4 + k] = DEFAULT_KLOBUCHAR_BETA[k]
    pos, azel = p.Arr1Ddouble(3), p.Arr1Ddouble(2)
    pos[0], pos[1], pos[2] = np.deg2rad(lat), np.deg2rad(lon), h
    azel[0], azel[1] = np.deg2rad(az), np.deg2rad(el)
    ref = p.ionmodel(p.gpst2time(2051, tow), ion, pos, azel)
    ours = klobuchar_delay_m(np.deg2rad(lat), np.deg2rad(lon), np.deg2rad(az), np.deg2rad(el), tow,
                             DEFAULT_KLOBUCHAR_ALPHA, DEFAULT_KLOBUCHAR_BETA)
    assert ours == pytest.approx(ref, abs=1e-6)


@pytest.mark.parametrize("lat, lon, az, el, h, tow", CASES)
def test_saastamoinen_matches_rtklib(lat, lon, az, el, h, tow):
    p = pytest.importorskip("pyrtklib")
    pos, azel = p.Arr1Ddouble(3), p.Arr1Ddouble(2)
    pos[0], pos[1], pos[2] = np.deg2rad(lat), np.deg2rad(lon), h
    azel[0], azel[1] = np.deg2rad(az), np.deg2rad(el)
    ref = p.tropmodel(p.gpst2time(2051, tow), pos, azel, 0.7)
    ours = saastamoinen_delay_m(np.deg2rad(lat), h, np.deg2rad(el))
    assert ours == pytest.approx(ref, abs=1e-6)


def test_delays_are_physical():
    el = np.deg2rad(np.array([5.0, 15.0, 45.0, 90.0]))
    trop = saastamoinen_delay_m(0.5, 10.0, el)
    assert np.all(np.diff(trop) < 0) and 2.2 < trop[-1] < 2.6  # ~2.3-2.5 m at zenith
    assert saastamoinen_delay_m(0.5, 10.0, -0.1) == 0.0
    iono = klobuchar_delay_m(0.4, 2.0, 1.0, el, 50400.0, DEFAULT_KLOBUCHAR_ALPHA, DEFAULT_KLOBUCHAR_BETA)
    assert np.all(np.diff(iono) < 0) and np.all(iono > 0)
