"""The wls_nc geometry restoration brings back only the strongest excluded signals, only where needed."""
from types import SimpleNamespace

import numpy as np

from pgnss_graph.perception.wls_nc import restore_for_geometry as _restore_for_geometry


def _records():
    # epoch 0: 6 GPS, 3 excluded (3 kept < 4 unknowns) -> 2 restored (to 5 = unknowns + 1)
    # epoch 1: 6 GPS, 1 excluded (5 kept) -> untouched
    ep = np.array([0] * 6 + [1] * 6)
    cn0 = np.array([45, 44, 43, 30, 38, 25, 45, 44, 43, 42, 41, 20], float)
    var = np.zeros(12)
    var[[3, 4, 5]] = np.inf
    var[11] = np.inf
    rc = SimpleNamespace(epoch=ep, n_epochs=2, usable=np.ones(12, bool), system=np.array(["G"] * 12),
                         cn0_dbhz=cn0)
    return rc, var


def test_restores_strongest_only_in_short_epochs():
    rc, var = _records()
    out = _restore_for_geometry(rc, var, ["G"], 30.0)
    assert np.all(out[[4, 3]] == 900.0)           # C/N0 38 and 30 come back, 25 stays out
    assert np.isinf(out[5]) and np.isinf(out[11])  # epoch 1 had enough satellites
    assert np.all(out[np.isfinite(var)] == 0.0)
    assert np.isinf(var[3])                        # input left alone


def test_second_constellation_counts_as_an_unknown():
    rc, var = _records()
    rc.system = np.array(["G", "G", "C", "G", "G", "G"] + ["G"] * 6)
    out = _restore_for_geometry(rc, var, ["G", "C"], 30.0)
    # kept: 2 G + 1 C = 3 < 5 unknowns -> 3 restored, all excluded ones of epoch 0
    assert np.all(np.isfinite(out[[3, 4, 5]]))


def _gdop(u: np.ndarray) -> float:
    G = np.column_stack([-u, np.ones(len(u))])
    return float(np.sqrt(np.trace(np.linalg.inv(G.T @ G))))


def test_a_bad_geometry_gets_the_strongest_signal_back():
    """Enough satellites but clustered: GDOP above the gate until one excluded signal returns."""
    from pgnss_graph.frames import EnuFrame

    frame = EnuFrame.at_geodetic(np.deg2rad(22.3), np.deg2rad(114.2), 5.0)
    rx = frame.to_ecef(np.zeros((1, 3)))[0]

    def sat(az_deg, el_deg):
        az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
        d = np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
        return frame.to_ecef(2.2e7 * d[None, :])[0]

    dirs = [(0, 60), (10, 62), (20, 58), (5, 70), (15, 65), (180, 30), (190, 35)]
    pos = np.array([sat(a, e) for a, e in dirs])
    u = (pos - rx) / np.linalg.norm(pos - rx, axis=1, keepdims=True)
    assert _gdop(u[:5]) > 30.0 and _gdop(u[:6]) < 30.0  # the construction does what it says
    var = np.zeros(7)
    var[[5, 6]] = np.inf
    cn0 = np.array([45, 45, 45, 45, 45, 40, 35], float)
    rc = SimpleNamespace(epoch=np.zeros(7, int), n_epochs=1, usable=np.ones(7, bool),
                         system=np.array(["G"] * 7), cn0_dbhz=cn0, sat_pos_ecef_m=pos)
    out = _restore_for_geometry(rc, var, ["G"], 30.0, pos_ecef_m=rx[None, :], max_gdop=30.0)
    assert out[5] == 900.0 and np.isinf(out[6])  # one signal (the stronger) was enough
    # without positions only the count rule applies: 5 kept >= 4 unknowns + 1 -> untouched
    assert np.all(np.isinf(_restore_for_geometry(rc, var, ["G"], 30.0)[[5, 6]]))
