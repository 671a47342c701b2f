"""Dropping model-blocked signals keeps a floor of signals (``nlos._restored``): from a wrong
position, or between tall walls, the model blocks nearly everything and the navigator would be
left with two or three measurements."""

import numpy as np

from pgnss_graph.navigation.nlos import _restored


def _case():
    n = 10
    drop = np.zeros(n, bool)
    drop[:8] = True  # the model blocks 8 of 10
    action = np.full(n, "los", dtype="<U13")
    deficit = np.array([-2.0, 5.0, -0.5, 12.0, -3.0, 0.0, np.nan, 8.0, 1.0, 0.0])
    return drop, action, deficit, np.ones(n)


def test_drop_keeps_the_strongest_blocked_signals_up_to_the_floor():
    drop, action, deficit, pr = _case()
    # 2 kept already; 4 more wanted, strongest first: 4 (-3.0), 0 (-2.0), 2 (-0.5), 5 (0.0)
    assert set(np.flatnonzero(_restored(drop, action, deficit, pr, min_kept=6))) == {4, 0, 2, 5}
    assert not _restored(drop, action, deficit, pr, min_kept=2).any()  # the floor is met
    assert set(np.flatnonzero(_restored(drop, action, deficit, pr, min_kept=4))) == {4, 0}
    # more wanted than strong ones: the weaker follow, a signal without C/N0 envelope last
    keep = _restored(drop, action, deficit, pr, min_kept=10)
    assert set(np.flatnonzero(keep)) == set(range(8))
    assert set(np.flatnonzero(_restored(drop, action, deficit, pr, min_kept=9))) == {4, 0, 2, 5, 1, 7, 3}


def test_restoring_only_near_the_envelope_and_only_usable_signals():
    drop, action, deficit, pr = _case()
    near = _restored(drop, action, deficit, pr, min_kept=10, max_deficit_db=0.0)
    assert set(np.flatnonzero(near)) == {4, 0, 2, 5}  # 1, 3, 7 are NLOS-weak, 6 unknown
    pr[4] = np.nan  # a signal without a pseudorange does not count
    assert 4 not in set(np.flatnonzero(_restored(drop, action, deficit, pr, min_kept=4)))
