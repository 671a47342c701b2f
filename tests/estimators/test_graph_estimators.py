"""Graph estimators on constructed GNSS data with known truth; the epoch builder; real data."""

import numpy as np
import pytest

from pgnss_graph.errors import SolverError
from pgnss_graph.estimators.batch import solve_batch
from pgnss_graph.estimators.fixed_lag import FixedLagEstimator, run_fixed_lag
from pgnss_graph.estimators.settings import GraphSettings
from pgnss_graph.frames import EnuFrame, geodetic_to_ecef
from pgnss_graph.gnss.constants import C_M_S
from pgnss_graph.gnss.epochs import GnssEpoch, nominal_interval_s
from pgnss_graph.gnss.geometry import geometric_range_m

FRAME = EnuFrame.at(geodetic_to_ecef(np.deg2rad(22.3), np.deg2rad(114.17), 5.0))
LEVER = np.array([-0.3, 0.0, 1.45])
AZEL = [(0, 80), (60, 40), (130, 25), (200, 55), (290, 30), (20, 35), (170, 60), (250, 20), (330, 65)]
SYS = ["G"] * 5 + ["C"] * 4


def truth(t):
    """Body origin: 8 m/s east, then turning north; yaw along the velocity."""
    x = 8.0 * t
    y = np.where(t > 20, 0.2 * (t - 20) ** 2, 0.0)
    vx = np.full_like(t, 8.0)
    vy = np.where(t > 20, 0.4 * (t - 20), 0.0)
    return np.column_stack([x, y, np.full_like(t, 0.5)]), np.column_stack([vx, vy, 0 * t])


def make_epochs(n=40, sigma=0.0, seed=0, t0=1.4e9):
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    pos, vel = truth(t)
    clk = {"G": 1e-4 + 2e-8 * t, "C": 1e-4 + 3e-8 + 2e-8 * t}
    eps = []
    for k in range(n):
        yaw = np.arctan2(vel[k, 1], vel[k, 0])
        r = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        ant_enu = pos[k] + r @ LEVER
        ant = FRAME.to_ecef(ant_enu)
        sats, svel = [], []
        for az, el in AZEL:
            a, h = np.deg2rad(az + 0.2 * k), np.deg2rad(el)
            d = np.array([np.sin(a) * np.cos(h), np.cos(a) * np.cos(h), np.sin(h)])
            sats.append(FRAME.to_ecef(ant_enu + 2.05e7 * d))
            svel.append(FRAME.R_enu_ecef.T @ np.array([2000.0, -1000.0, 500.0]) * (1 if az < 180 else -1))
        sats, svel = np.array(sats), np.array(svel)
        rng_m, los = geometric_range_m(sats, ant)
        c = np.array([clk[s][k] for s in SYS])
        sat_clk = np.full(len(SYS), 5e-5)
        pr = rng_m + C_M_S * (c - sat_clk) + sigma * rng.standard_normal(len(SYS))
        v_ant = FRAME.R_enu_ecef.T @ vel[k]
        rate = np.einsum("ij,ij->i", los, svel - v_ant) + C_M_S * 2e-8 + 0.05 * sigma * rng.standard_normal(len(SYS))
        eps.append(GnssEpoch(
            index=k, t_s=t0 + t[k], sat=np.array([f"{s}{i:02d}" for i, s in enumerate(SYS)]),
            system=np.array(SYS), pr_m=pr, pr_sigma_m=np.full(len(SYS), max(sigma, 0.5)),
            sat_pos_ecef_m=sats, sat_vel_ecef_m_s=svel, sat_clk_s=sat_clk, sat_clk_drift_s_s=np.zeros(len(SYS)),
            rate_m_s=rate, rate_sigma_m_s=np.full(len(SYS), 0.1), wavelength_m=np.full(len(SYS), 0.19),
            el_rad=np.full(len(SYS), 0.7), az_rad=np.zeros(len(SYS)), cn0_dbhz=np.full(len(SYS), 45.0),
            spp_ecef_m=ant + rng.normal(0, 5.0, 3), spp_clock_s={"G": clk["G"][k], "C": clk["C"][k]},
            correction_m=np.zeros(len(SYS))))
    truth_ant = np.array([FRAME.to_ecef(pos[k] + np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0],
                                                            [0, 0, 1]]) @ LEVER)
                          for k, y in enumerate(np.arctan2(vel[:, 1], vel[:, 0]))])
    return eps, truth_ant


SETTINGS = GraphSettings(marginals=True)


def test_batch_recovers_noise_free_truth():
    eps, ant = make_epochs()
    est = solve_batch(eps, SETTINGS, FRAME, LEVER, ["G", "C"])
    err = np.linalg.norm(est.antenna_ecef_m - ant, axis=1)
    assert err.max() < 0.05
    assert np.allclose(est.clocks_s["G"], 1e-4 + 2e-8 * np.arange(40), atol=2e-10)


def test_fixed_lag_streaming_matches_batch_and_records_latency():
    eps, ant = make_epochs(sigma=1.0, seed=1)
    b = solve_batch(eps, SETTINGS, FRAME, LEVER, ["G", "C"])
    f = run_fixed_lag(eps, SETTINGS, FRAME, LEVER, ["G", "C"])
    eb = np.linalg.norm(b.antenna_ecef_m - ant, axis=1)
    ef = np.linalg.norm(f.antenna_ecef_m - ant, axis=1)
    assert eb.mean() < 1.0 and ef.mean() < 1.5
    assert np.all(np.isfinite(f.latency_s)) and f.latency_s.size == 40
    # Marginal covariances are honest: NEES of the batch positions near 3 (3-D).
    enu_err = (b.antenna_ecef_m - ant) @ FRAME.R_enu_ecef.T
    nees = np.array([e @ np.linalg.solve(c, e) for e, c in zip(enu_err, b.cov_antenna_enu_m2)])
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
    assert np.linalg.norm(est.antenna_ecef_m[16] - ant[16]) < 2.0


def test_nominal_interval():
    assert nominal_interval_s(np.array([0.997, 1.997, 2.998, 3.997])) == 1.0
    assert nominal_interval_s(np.array([10.0, 10.2, 10.3999998, 10.6])) == pytest.approx(0.2)
