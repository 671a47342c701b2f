"""The city methods' decision rules (``navigation.nlos``), on explicit constructions: the HDOP
of a known geometry, the geometry floor, the running C/N0 level, and a street with one building
where only C/N0-confirmed model-blocked signals are dropped."""

import numpy as np
import pytest

from pgnss_graph.citymodel.footprints import Footprint
from pgnss_graph.frames import EnuFrame
from pgnss_graph.gnss.epochs import GnssEpoch
from pgnss_graph.navigation.nlos import (MODEL_BLOCKED, NlosDecider, NlosSettings, RunningMedian,
                                         restored_for_hdop, hdop)
from pgnss_graph.perception.cn0_model import Cn0Envelope

FRAME = EnuFrame.at_geodetic(np.deg2rad(22.3), np.deg2rad(114.17), 5.0)


def _dirs(azel_deg):
    a, e = np.deg2rad(np.asarray(azel_deg, float)).T
    return np.column_stack([np.sin(a) * np.cos(e), np.cos(a) * np.cos(e), np.sin(e)])


def test_hdop_of_four_horizon_satellites_and_one_at_zenith_is_one():
    # G = [-u, 1]: N = diag(2, 2) in the horizontal, so Q_ee = Q_nn = 1/2 and HDOP = 1
    d = _dirs([[0, 0], [90, 0], [180, 0], [270, 0], [0, 90]])
    assert hdop(d, np.array(["G"] * 5)) == pytest.approx(1.0, abs=1e-9)
    # against the explicit inverse for a random geometry with two clocks
    rng = np.random.default_rng(3)
    d = _dirs(np.column_stack([rng.uniform(0, 360, 9), rng.uniform(10, 85, 9)]))
    sy = np.array(list("GGGGGCCCC"))
    G = np.column_stack([-d, sy == "G", sy == "C"]).astype(float)
    Q = np.linalg.inv(G.T @ G)
    assert hdop(d, sy) == pytest.approx(np.sqrt(Q[0, 0] + Q[1, 1]), rel=1e-9)
    two = [0, 1, 5, 6]  # G, G, C, C
    assert hdop(d[two], sy[two]) == np.inf  # 4 signals for 3 + 2 unknowns


def test_geometry_floor_restores_the_least_blocked_until_the_hdop_is_met():
    # three high satellites kept; five low ones around the horizon dropped
    d = _dirs([[0, 80], [120, 75], [240, 78], [0, 15], [90, 20], [180, 12], [270, 18], [45, 10]])
    sy = np.array(["G"] * 8)
    drop = np.array([False, False, False, True, True, True, True, True])
    share = np.array([0.0, 0.0, 0.0, 0.95, 0.82, 1.0, 0.9, 1.0])
    deficit = np.array([0, 0, 0, 10, 12, 8, 15, 9], float)
    action = np.full(8, "los", dtype="<U13")
    pr = np.ones(8)
    assert hdop(d[~drop], sy[~drop]) > 3.0
    back = restored_for_hdop(drop, action, share, deficit, pr, d, sy, 3.0)
    got = np.flatnonzero(back)
    # least blocked first: 4 (0.82), 6 (0.90), 3 (0.95) ..., just as many as the HDOP needs
    order = [4, 6, 3, 7, 5]
    assert list(got) == sorted(order[:got.size])
    keep = ~drop | back
    assert hdop(d[keep], sy[keep]) <= 3.0
    fewer = keep.copy()
    fewer[order[got.size - 1]] = False
    assert hdop(d[fewer], sy[fewer]) > 3.0  # one fewer would not do
    # three kept signals cannot solve 3 + 1 unknowns: even a lax limit brings the least blocked back
    assert list(np.flatnonzero(restored_for_hdop(drop, action, share, deficit, pr, d, sy, 50.0))) == [4]


def test_running_median_is_the_median_of_what_it_saw():
    rm = RunningMedian(min_count=50)
    rng = np.random.default_rng(1)
    x = rng.normal(9.0, 4.0, 40)
    rm.add(x)
    assert rm.value() == 0.0  # too few yet
    y = rng.normal(9.0, 4.0, 400)
    rm.add(np.r_[y, np.nan])
    assert rm.value() == pytest.approx(np.median(np.r_[x, y]), abs=0.5)


def _street_epoch(cn0_dbhz: np.ndarray) -> tuple[GnssEpoch, np.ndarray]:
    """Receiver at the ENU origin, a 20 m tall block 10-30 m north of it; 10 satellites, the
    first two low in the north (behind the block), the others clear."""
    azel = [[0, 20], [10, 30], [90, 40], [150, 60], [200, 35], [250, 50], [300, 70], [120, 15], [60, 55],
            [220, 80]]
    d = _dirs(azel)
    ant = FRAME.to_ecef(np.zeros(3))
    sats = FRAME.to_ecef(2.0e7 * d) + 0.0
    n = len(azel)
    el = np.deg2rad([e for _, e in azel])
    ep = GnssEpoch(index=0, t_s=1e9, sat=np.array([f"G{i:02d}" for i in range(n)]), system=np.array(["G"] * n),
                   pr_m=np.full(n, 2.2e7), pr_sigma_m=np.full(n, 3.0), sat_pos_ecef_m=sats,
                   sat_vel_ecef_m_s=np.zeros((n, 3)), sat_clk_s=np.zeros(n), sat_clk_drift_s_s=np.zeros(n),
                   rate_m_s=np.full(n, np.nan), rate_sigma_m_s=np.full(n, 0.1), wavelength_m=np.full(n, 0.19),
                   el_rad=el, az_rad=np.zeros(n), cn0_dbhz=np.asarray(cn0_dbhz, float), spp_ecef_m=ant,
                   spp_clock_s={"G": 0.0}, correction_m=np.zeros(n), rec_index=np.arange(n))
    return ep, d


BLOCK = Footprint(np.array([[-40.0, 10.0], [40.0, 10.0], [40.0, 30.0], [-40.0, 30.0]]), -2.0, 20.0, "block")


def _decider(**kw) -> NlosDecider:
    s = NlosSettings(lidar=False, complete_with_city_model=False, drop_model_blocked="all", min_kept=0,
                     drop_cn0_margin_db=6.0, unconfirmed_sigma_m=5.0, **kw)
    return NlosDecider(s, FRAME, np.zeros(3), None, [BLOCK],
                       envelope=Cn0Envelope(np.array([45.0]), np.array([45.0])))


def test_only_model_blocked_signals_their_cn0_confirms_are_dropped():
    ep, _ = _street_epoch(np.full(10, 45.0))
    dec = _decider()
    first = dec.decide(ep, np.eye(3), np.zeros(3), None, 0.5)
    assert list(np.flatnonzero(first.model_blocked)) == [0, 1]
    # strong signals behind the block are not confirmed: kept, down-weighted
    assert list(first.action[:2]) == ["downweighted", "downweighted"] and (first.action[2:] == "los").all()
    assert np.allclose(first.extra_var_m2[:2], 25.0)
    cn0 = np.full(10, 45.0)
    cn0[0] = 30.0  # 15 dB below the envelope: confirmed; satellite 1 stays strong
    ep2, _ = _street_epoch(cn0)
    d2 = dec.decide(ep2, np.eye(3), np.zeros(3), None, 0.5)
    assert d2.action[0] == MODEL_BLOCKED and np.isinf(d2.extra_var_m2[0])
    assert d2.action[1] == "downweighted" and (d2.action[2:] == "los").all()
    assert d2.antenna_enu_m is not None and np.allclose(d2.antenna_enu_m, 0.0)
    assert d2.blocked_share[0] == pytest.approx(1.0) and d2.blocked_share[5] == 0.0


def test_an_uncertain_prediction_is_not_a_decision():
    # 12 m of horizontal uncertainty: from candidates beyond the block's ends the low northern
    # lines of sight pass, so the share stays below 0.8 and nothing is dropped
    cn0 = np.full(10, 45.0)
    cn0[:2] = 25.0
    ep, _ = _street_epoch(cn0)
    exact = _decider().decide(ep, np.eye(3), np.zeros(3), None, 0.5)
    assert (exact.action[:2] == MODEL_BLOCKED).all()
    far = _decider(shadow_above_sigma_m=1e9).decide(ep, np.eye(3), np.array([0.0, -45.0, 0.0]), None, 40.0)
    assert far.blocked_share[0] < 0.8 and not (far.action == MODEL_BLOCKED).any()
