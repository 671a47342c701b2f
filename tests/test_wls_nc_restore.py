"""The wls_nc geometry restoration brings back only the strongest excluded signals, only where needed."""
from types import SimpleNamespace

import numpy as np

from pgnss_graph.pipeline import _restore_for_geometry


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
