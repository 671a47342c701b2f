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


def _epoch_at(antenna_ecef_m, excess_m, clock_m=1234.5):
    """Eight GPS satellites around the antenna with pseudoranges built from the explicit range
    (Sagnac included, as the estimators model it), a receiver clock and per-signal excess paths."""
    from pgnss_graph.frames import EnuFrame
    from pgnss_graph.gnss.constants import C_M_S
    from pgnss_graph.gnss.epochs import GnssEpoch
    from pgnss_graph.gnss.geometry import geometric_range_m

    fr = EnuFrame.at(antenna_ecef_m)
    az = np.radians(np.arange(8) * 45.0)
    el = np.radians([15, 30, 45, 60, 75, 25, 40, 55])
    d = np.column_stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])
    sat = antenna_ecef_m + 2.2e7 * (d @ fr.R_enu_ecef)
    sat_clk = np.linspace(-1e-4, 1e-4, 8)
    rng, _ = geometric_range_m(sat, antenna_ecef_m)
    pr = rng - C_M_S * sat_clk + clock_m + np.asarray(excess_m, float)
    z = np.zeros(8)
    ep = GnssEpoch(index=0, t_s=0.0, sat=np.array([f"G{i + 1:02d}" for i in range(8)]),
                   system=np.full(8, "G"), pr_m=pr, pr_sigma_m=np.full(8, 3.0), sat_pos_ecef_m=sat,
                   sat_vel_ecef_m_s=np.zeros((8, 3)), sat_clk_s=sat_clk, sat_clk_drift_s_s=z,
                   rate_m_s=z, rate_sigma_m_s=z, wavelength_m=np.full(8, 0.19), el_rad=el, az_rad=az,
                   cn0_dbhz=np.full(8, 45.0), spp_ecef_m=np.full(3, np.nan), spp_clock_s={},
                   correction_m=z, rec_index=np.arange(8))
    return ep, fr, el


def test_a_correction_the_residual_contradicts_is_vetoed():
    from pgnss_graph.navigation.nlos import contradicted_corrections

    ant = np.array([-2416634.0, 5387597.0, 2403211.0])
    true_excess = np.array([0, 0, 0, 0, 0, 0, 25.0, 0.0])  # signal 6 reflected; 7 line of sight
    ep, fr, el = _epoch_at(ant, true_excess)
    action = np.array(["los"] * 6 + ["corrected", "corrected"], dtype="<U13")
    model_excess = np.array([0, 0, 0, 0, 0, 0, 20.0, 20.0])
    veto = contradicted_corrections(ep, ant, action, model_excess, el, sigma_h_m=1.0)
    assert list(np.flatnonzero(veto)) == [7]  # the LOS signal's 20 m correction is refused
    # a 2 m prediction error leaves the decision as it is
    off = ant + fr.R_enu_ecef.T @ np.array([2.0, 0.0, 0.0])
    assert list(np.flatnonzero(contradicted_corrections(ep, off, action, model_excess, el, 2.0))) == [7]
    # a prediction too uncertain to tell 20 m from zero decides nothing
    assert not contradicted_corrections(ep, ant, action, model_excess, el, sigma_h_m=25.0).any()
    # too few line-of-sight signals for the clock: nothing is tested
    few = np.array(["los", "los"] + ["excluded"] * 4 + ["corrected", "corrected"], dtype="<U13")
    assert not contradicted_corrections(ep, ant, few, model_excess, el, sigma_h_m=1.0).any()
