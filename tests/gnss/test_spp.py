"""Snapshot solvers: exact recovery on constructed data, FDE, availability; real-data accuracy."""

import numpy as np
import pytest

from pgnss_graph.evaluation.metrics import evaluate
from pgnss_graph.evaluation.trajectory_io import Trajectory, read_trajectory
from pgnss_graph.frames import EnuFrame, geodetic_to_ecef
from pgnss_graph.gnss.constants import C_M_S
from pgnss_graph.gnss.geometry import geometric_range_m
from pgnss_graph.gnss.observables import CodeObservables
from pgnss_graph.gnss.pipeline import snapshot_from_files
from pgnss_graph.gnss.spp import Method, SppConfig, solve_snapshot
from tests.conftest import data_path

RX = geodetic_to_ecef(np.deg2rad(22.3), np.deg2rad(114.2), 10.0)


def _constructed(n_epochs=5, sats=None, clocks=None, outlier=None, seed=0):
    """Noise-free pseudoranges of satellites at given (system, az, el) from a known receiver."""
    sats = sats or [("G", 0, 80), ("G", 60, 40), ("G", 130, 25), ("G", 200, 55), ("G", 290, 30),
                    ("C", 20, 35), ("C", 170, 60), ("C", 250, 20), ("G", 330, 65)]
    clocks = clocks or {"G": 1234.5, "C": -567.8}
    frame = EnuFrame.at(RX)
    rows = []
    for e in range(n_epochs):
        for k, (sys, az, el) in enumerate(sats):
            a, h = np.deg2rad(az + 3 * e), np.deg2rad(el)
            d = np.array([np.sin(a) * np.cos(h), np.cos(a) * np.cos(h), np.sin(h)])
            sat = frame.to_ecef(2.05e7 * d)
            rows.append((e, f"{sys}{k + 1:02d}", sys, sat))
    n = len(rows)
    pos = np.array([r[3] for r in rows])
    rng, _ = geometric_range_m(pos, RX)
    clk_sat = np.linspace(-1e-4, 1e-4, n)
    pr = rng + np.array([clocks[r[2]] for r in rows]) - C_M_S * clk_sat
    if outlier is not None:
        pr[outlier[0]] += outlier[1]
    co = CodeObservables(
        epoch=np.array([r[0] for r in rows]), sat=np.array([r[1] for r in rows]),
        system=np.array([r[2] for r in rows]), signal=np.array(["C1C"] * n), pr_m=pr,
        cn0_dbhz=np.full(n, 45.0), doppler_hz=np.full(n, np.nan),
        wavelength_m=np.full(n, 0.19), sat_pos_ecef_m=pos, sat_vel_ecef_m_s=np.zeros((n, 3)),
        sat_clk_s=clk_sat, sat_clk_drift_s_s=np.zeros(n), status=np.zeros(n, np.int8),
        epoch_week=np.full(n_epochs, 2051), epoch_tow_s=46800.0 + np.arange(n_epochs))
    return co


NO_ATMOSPHERE = dict(iono=False, tropo=False)


@pytest.mark.parametrize("method", ["ls", "wls"])
def test_noise_free_data_are_recovered_exactly(method):
    co = _constructed()
    sol = solve_snapshot(co, SppConfig.for_method(method, **NO_ATMOSPHERE))
    assert sol.available.all()
    assert np.max(np.abs(sol.pos_ecef_m - RX)) < 1e-4
    assert sol.clock_systems == ["G", "C"]
    assert np.allclose(sol.clock_m, [1234.5, -567.8], atol=1e-4)
    # The solution time is the tag corrected by the (GPS) receiver clock.
    assert np.allclose(sol.tow_s, co.epoch_tow_s - 1234.5 / C_M_S, atol=1e-12)
    assert np.all(sol.n_sat == 9) and np.all(sol.hdop > 0.3) and np.all(sol.hdop < 3)


def test_fde_excludes_the_faulty_satellite():
    co = _constructed(n_epochs=1, outlier=(3, 80.0))
    sol = solve_snapshot(co, SppConfig(robust="none", **NO_ATMOSPHERE))
    assert sol.rec_excluded.tolist() == [i == 3 for i in range(co.pr_m.size)]
    assert np.linalg.norm(sol.pos_ecef_m[0] - RX) < 1e-3
    no_fde = solve_snapshot(co, SppConfig(robust="none", fde=False, **NO_ATMOSPHERE))
    assert np.linalg.norm(no_fde.pos_ecef_m[0] - RX) > 5.0


def test_too_few_satellites_is_unavailable_with_reason():
    co = _constructed(n_epochs=2, sats=[("G", 0, 80), ("G", 90, 40), ("G", 180, 30), ("C", 270, 50)])
    sol = solve_snapshot(co, SppConfig(**NO_ATMOSPHERE))
    assert not sol.available.any()
    assert all("too few satellites: 4 usable for 5 unknowns" in r for r in sol.reason)
    assert np.isnan(sol.pos_ecef_m).all() and (sol.status == "unavailable").all()
    # Drop the BeiDou clock: 3 GPS satellites are still too few.
    co2 = co.subset(co.system == "G")
    sol2 = solve_snapshot(co2, SppConfig(**NO_ATMOSPHERE))
    assert "3 usable for 4 unknowns" in sol2.reason[0]


def test_elevation_mask_is_applied_and_reported():
    sats = [("G", 0, 80), ("G", 90, 40), ("G", 180, 30), ("G", 270, 50), ("G", 45, 8)]
    co = _constructed(n_epochs=1, sats=sats)
    sol = solve_snapshot(co, SppConfig(elev_mask_deg=10.0, **NO_ATMOSPHERE))
    assert sol.available[0] and sol.n_sat[0] == 4 and not sol.rec_used[4]
    sol = solve_snapshot(co.subset(np.arange(5) != 0), SppConfig(elev_mask_deg=10.0, **NO_ATMOSPHERE))
    assert "1 below the elevation mask" in sol.reason[0]


@pytest.mark.realdata
def test_tst_urban_wls_accuracy_and_availability(tst_files):
    run = snapshot_from_files(tst_files["obs"], tst_files["nav"], method="wls", systems="GC")
    sol = run.solution
    est = Trajectory(sol.week * 604800.0 + sol.tow_s, sol.pos_ecef_m, sol.available)
    stats = evaluate(est, read_trajectory(tst_files["truth"]))
    assert stats.n_epochs == 485
    assert stats.availability >= 0.95
    assert stats.h_mean_m <= 15.0
    assert not np.isnan(sol.pos_ecef_m[sol.available]).any()


@pytest.mark.realdata
def test_gsi_single_point_open_sky():
    d = data_path("gsi-static-2005")
    run = snapshot_from_files(d / "07590920.05o", [d / "07590920.05n"], method="wls", systems="G")
    sol = run.solution
    est = Trajectory(sol.week * 604800.0 + sol.tow_s, sol.pos_ecef_m, sol.available)
    stats = evaluate(est, read_trajectory("-3976219.5082,3382372.5671,3652512.9849"))
    assert stats.availability >= 0.95 and stats.h_mean_m <= 1.0  # GDOP > 30 at the end (RTKLIB: 115/120)


@pytest.mark.realdata
def test_ls_is_unweighted_and_worse_than_wls_in_the_canyon(tst_files):
    truth = read_trajectory(tst_files["truth"])
    out = {}
    for m in (Method.LS, Method.WLS):
        sol = snapshot_from_files(tst_files["obs"], tst_files["nav"], method=m, systems="GC").solution
        out[m] = evaluate(Trajectory(sol.week * 604800.0 + sol.tow_s, sol.pos_ecef_m, sol.available),
                          truth)
    assert out[Method.WLS].h_mean_m < out[Method.LS].h_mean_m
