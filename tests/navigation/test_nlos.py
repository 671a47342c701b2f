"""Dropping model-blocked signals keeps a floor of signals the receiver hears at line-of-sight
power (``nlos._restored``): from a wrong position the model blocks line-of-sight signals."""

import numpy as np

from pgnss_graph.navigation.nlos import _restored


def test_drop_keeps_the_strongest_blocked_signals_up_to_the_floor():
    n = 10
    drop = np.zeros(n, bool)
    drop[:8] = True  # the model blocks 8 of 10
    action = np.full(n, "los", dtype="<U13")
    deficit = np.array([-2.0, 5.0, -0.5, 12.0, -3.0, 0.0, np.nan, 8.0, 1.0, 0.0])
    pr = np.ones(n)
    keep = _restored(drop, action, deficit, pr, min_kept=6)
    # 2 kept already; 4 more wanted; candidates at or above the envelope: 4 (-3.0), 0 (-2.0),
    # 2 (-0.5), 5 (0.0); 1, 3, 7 are weak (NLOS-like power), 6 has no C/N0 envelope yet
    assert set(np.flatnonzero(keep)) == {4, 0, 2, 5}
    assert not _restored(drop, action, deficit, pr, min_kept=2).any()  # the floor is met
    keep3 = _restored(drop, action, deficit, pr, min_kept=4)
    assert set(np.flatnonzero(keep3)) == {4, 0}  # strongest first
    pr[4] = np.nan  # a signal without a pseudorange does not count
    assert 4 not in set(np.flatnonzero(_restored(drop, action, deficit, pr, min_kept=4)))
