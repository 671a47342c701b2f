"""Graph estimators on constructed GNSS data with known truth; the epoch builder; real data."""

import numpy as np
import pytest

from pgnss_graph.errors import SolverError
from pgnss_graph.estimators.batch import solve_batch
from pgnss_graph.estimators.fixed_lag import FixedLagEstimator, run_fixed_lag
from pgnss_graph.estimators.settings import GraphSettings
from pgnss_graph.gnss.epochs import nominal_interval_s
from pgnss_graph.sim.synthetic_gnss import FRAME as SYN_FRAME
from pgnss_graph.sim.synthetic_gnss import LEVER_ARM_M, synthetic_epochs

FRAME, LEVER = SYN_FRAME, LEVER_ARM_M


def make_epochs(n=40, sigma=0.0, seed=0):
    return synthetic_epochs(n, sigma, seed)


SETTINGS = GraphSettings(marginals=True)


def test_batch_recovers_noise_free_truth():
    eps, ant = make_epochs()
    est = solve_batch(eps, SETTINGS, FRAME, LEVER, ["G", "C"])
    err = np.linalg.norm(est.pos_ecef_m - ant, axis=1)
    assert err.max() < 0.05
    assert np.allclose(est.clocks_s["G"], 1e-4 + 2e-8 * np.arange(40), atol=2e-10)


def test_fixed_lag_streaming_matches_batch_and_records_latency():
    eps, ant = make_epochs(sigma=1.0, seed=1)
    b = solve_batch(eps, SETTINGS, FRAME, LEVER, ["G", "C"])
    f = run_fixed_lag(eps, SETTINGS, FRAME, LEVER, ["G", "C"])
    eb = np.linalg.norm(b.pos_ecef_m - ant, axis=1)
    ef = np.linalg.norm(f.pos_ecef_m - ant, axis=1)
    assert eb.mean() < 1.0 and ef.mean() < 1.5
    assert np.all(np.isfinite(f.latency_s)) and f.latency_s.size == 40
    # Marginal covariances are honest: NEES of the batch positions near 3 (3-D).
    enu_err = (b.pos_ecef_m - ant) @ FRAME.R_enu_ecef.T
    nees = np.array([e @ np.linalg.solve(c, e) for e, c in zip(enu_err, b.cov_enu_m2)])
    assert 0.5 < nees.mean() < 8.0


def test_streaming_api_rejects_out_of_order_epochs():
    eps, _ = make_epochs(n=5)
    est = FixedLagEstimator(SETTINGS, FRAME, LEVER, ["G", "C"])
    est.process(eps[1])
    with pytest.raises(SolverError, match="time order"):
        est.process(eps[0])


def test_epochs_without_satellites_still_get_states():
    eps, ant = make_epochs(sigma=0.5, seed=2)
    for k in (15, 16, 17):  # a three-second outage
        e = eps[k]
        keep = np.zeros(e.n, bool)
        for name in ("sat", "system", "pr_m", "pr_sigma_m", "sat_clk_s", "sat_clk_drift_s_s", "rate_m_s",
                     "rate_sigma_m_s", "wavelength_m", "el_rad", "az_rad", "cn0_dbhz", "correction_m"):
            setattr(e, name, getattr(e, name)[keep])
        e.sat_pos_ecef_m = e.sat_pos_ecef_m[keep]
        e.sat_vel_ecef_m_s = e.sat_vel_ecef_m_s[keep]
        e.spp_ecef_m = np.full(3, np.nan)
    est = solve_batch(eps, SETTINGS, FRAME, LEVER, ["G", "C"])
    assert est.available.all()
    assert np.linalg.norm(est.pos_ecef_m[16] - ant[16]) < 2.0


def test_nominal_interval():
    assert nominal_interval_s(np.array([0.997, 1.997, 2.998, 3.997])) == 1.0
    assert nominal_interval_s(np.array([10.0, 10.2, 10.3999998, 10.6])) == pytest.approx(0.2)


def test_causal_intervals_know_only_the_steps_so_far():
    from pgnss_graph.gnss.epochs import causal_intervals_s

    tags = np.array([10.0, 10.2, 10.3999998, 10.6, 12.6, 12.8])  # a 2 s gap after the fourth epoch
    iv = causal_intervals_s(tags)
    assert iv[0] == pytest.approx(1e-3)  # no step yet: the tag to the millisecond
    assert iv[1:] == pytest.approx(0.2)  # the gap does not move the median of the steps
    cut = causal_intervals_s(tags[:3])
    assert np.array_equal(cut, iv[:3])  # a shorter file gives its epochs the same grid
    assert causal_intervals_s(tags, header_interval_s=0.2) == pytest.approx(np.full(6, 0.2))


def test_causal_intervals_distrust_a_header_the_tags_contradict():
    from pgnss_graph.gnss.epochs import causal_intervals_s

    tags = 100.0 + 0.2 * np.arange(8)  # 5 Hz data whose header says INTERVAL 1.000
    iv = causal_intervals_s(tags, header_interval_s=1.0)
    assert iv[0] == 1.0  # nothing contradicts the header before the first step
    assert iv[1:] == pytest.approx(0.2)


@pytest.mark.parametrize("tags, expected", [
    # clock-offset tags of a 1 Hz receiver: snapped to whole seconds
    ([0.997, 1.997, 2.998, 3.997, 5.001], [0.997, 2.0, 3.0, 4.0, 5.0]),
    # 5 Hz float noise, a missing epoch: on the 0.2 s grid
    ([10.0, 10.2, 10.3999998, 10.6000001, 11.0, 11.2], [10.0, 10.2, 10.4, 10.6, 11.0, 11.2]),
    # irregular spacing far off the grid: on the millisecond (no two epochs share a time)
    ([20.0, 20.2, 20.4, 20.5500002, 20.6, 20.8, 20.93], [20.0, 20.2, 20.4, 20.55, 20.6, 20.8, 20.93]),
    # ... and off the millisecond too: the tag's own time
    ([30.0, 30.2, 30.4, 30.4512345, 30.6], [30.0, 30.2, 30.4, 30.4512345, 30.6]),
])
def test_epoch_grid_snaps_only_clock_offsets(tags, expected):
    from pgnss_graph.gnss.epochs import EpochGrid

    week = 2300
    out, off = EpochGrid().map(np.full(len(tags), week), np.array(tags))
    assert out - week * 604800.0 == pytest.approx(expected, abs=1e-6)
    assert off == pytest.approx(np.array(tags) - np.array(expected), abs=1e-12)  # from the TOW: exact
    assert np.all(np.diff(out) > 0)
    # causal: one tag at a time gives the same times
    g = EpochGrid()
    assert [g.nominal(week, t)[0] for t in tags] == pytest.approx(list(out), abs=0)


def test_epoch_grid_with_a_wrong_header_interval_keeps_5hz_epochs_apart():
    from pgnss_graph.gnss.epochs import EpochGrid

    tags = 300.0 + 0.2 * np.arange(20) + np.tile([0.0, -2e-7, 1e-7, 0.0], 5)
    out, off = EpochGrid(header_interval_s=1.0).map(np.full(20, 2300), tags)
    assert np.all(np.diff(out) > 0.1)
    # the float tags are snapped; the offsets are the float noise itself, to 1e-12 s
    assert off == pytest.approx(np.tile([0.0, -2e-7, 1e-7, 0.0], 5), abs=1e-12)


def test_epoch_grid_rejects_repeated_tags():
    from pgnss_graph.gnss.epochs import EpochGrid

    with pytest.raises(ValueError, match="repeated or out-of-order"):
        EpochGrid().map(np.full(3, 2300), np.array([1.0, 2.0, 2.0]))


def _late_prior_run(hold_window_s, with_prior, n=16, lag_s=5.0):
    """Stream ``n`` epochs with a 5 s window; at the last epoch a strong position prior 3 m east
    of that state's estimate (a city-model match, late). ``hold_window_s``: the window of every
    update before the prior's (None: the lag). Returns state 0's final smoothed position and the
    estimator."""
    import gtsam

    from pgnss_graph.factors import keys as K

    s = SETTINGS.model_copy(update={"lag_s": lag_s})
    eps, _ = make_epochs(n=n, sigma=0.5, seed=4)
    est = FixedLagEstimator(s, FRAME, LEVER, ["G", "C"])
    for k, ep in enumerate(eps):
        extra = None
        if k == n - 1 and with_prior:
            p = est.predict_pose(1.0)
            shifted = gtsam.Pose3(p.rotation(), gtsam.Point3(*(np.asarray(p.translation()) + [3.0, 0.0, 0.0])))
            extra = gtsam.NonlinearFactorGraph()
            extra.add(gtsam.PriorFactorPose3(K.X(k), shifted, gtsam.noiseModel.Diagonal.Sigmas(
                np.r_[np.full(3, 1e-3), np.full(3, 0.05)])))
        est.process(ep, extra, window_s=hold_window_s)
    # one more epoch with the ordinary window: the held states leave now
    more, _ = make_epochs(n=n + 1, sigma=0.5, seed=4)
    est.process(more[-1])
    return np.asarray(est.smoothed[0].pose.translation()), est


def test_a_held_window_lets_a_late_match_reach_the_first_states():
    """process(window_s=...) keeps states past lag_s (the navigator's hold until its first
    match): a prior at the 16th epoch moves state 0's smoothed estimate; with the plain 5 s
    window state 0 had left and the prior cannot move it. Once the window is back to lag_s the
    held states leave."""
    free, est_free = _late_prior_run(None, with_prior=True)
    alone, _ = _late_prior_run(None, with_prior=False)
    held, est_held = _late_prior_run(100.0, with_prior=True)
    held_alone, _ = _late_prior_run(100.0, with_prior=False)
    assert np.allclose(free, alone, atol=1e-9)  # left before the prior: untouched by it
    assert np.linalg.norm(held - held_alone) > 0.05  # held: the prior reached it
    # after the last update (window back to 5 s) only the last ~5 s of states remain
    from pgnss_graph.factors import keys as K

    def in_window(est):
        v = est.smoother.calculateEstimate()
        return [j for j in range(est.k + 1) if v.exists(K.X(j))]

    assert in_window(est_held) == in_window(est_free) and 0 not in in_window(est_held)
    assert len(in_window(est_free)) < est_free.k + 1
