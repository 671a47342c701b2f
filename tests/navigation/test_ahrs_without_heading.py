"""A data set whose AHRS gives no heading (``imu.ahrs.heading: none``: roll and pitch only, a
huge yaw variance in every message, a yaw that is the gyro's integral from a random start).

The reader flags every sample; the GNSS and fusion navigators and the UKF run on it, and none
uses the yaw it did not get: turning every published yaw by 100 degrees changes none of their
estimates. The UKF starts from the Doppler's heading, and still takes roll and pitch from the
AHRS; the graph navigators take the heading of their estimated velocity while driving.
"""

from __future__ import annotations

import numpy as np
import pytest

import pgnss_graph as pg
from pgnss_graph.config import RunConfig
from pgnss_graph.navigation.navigator import heading_stand_in
from pgnss_graph.sim.scenario import load_scenario, scenario_to_yaml


@pytest.fixture(scope="module")
def no_heading(tmp_path_factory):
    root = tmp_path_factory.mktemp("no_heading")
    sc = load_scenario("short_test")
    sc.name = "short_no_heading"
    sc.vehicle.duration_s = 20.0
    sc.imu.ahrs.heading = "none"
    (root / "scenario.yaml").write_text(scenario_to_yaml(sc))
    mp = pytest.MonkeyPatch()
    mp.setenv("PGNSS_CACHE_DIR", str(root / "cache"))
    cfg = RunConfig.model_validate({"name": sc.name, "plots": False, "methods": ["fusion_fixed_lag", "ukf"],
                                    "dataset": {"kind": "simulated", "scenario": str(root / "scenario.yaml")}})
    try:
        yield pg.load_dataset(cfg)
    finally:
        mp.undo()


def _turn_published_yaw(ds, angle_rad: float) -> None:
    imu = ds.data.imu()
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    imu.R_w_body = np.einsum("ij,njk->nik", Rz, imu.R_w_body)


def _runs(ds):
    out = []
    for make in (lambda lid: pg.navigator(ds, "gnss", lidar=lid), lambda lid: pg.navigator(ds, "fusion", lidar=lid),
                 lambda lid: pg.ukf(ds, lidar=lid)):
        lid = ds.recorded_lidar()
        out.append(make(lid).run(ds.recorded_events(lid)))
    return out


def test_the_heading_stand_in_is_the_velocity_while_driving():
    R_pred = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # yaw 90 deg
    assert heading_stand_in(R_pred, None) is R_pred
    assert heading_stand_in(R_pred, np.array([1.0, 1.0, 0.0])) is R_pred  # 1.4 m/s: too slow
    R = heading_stand_in(R_pred, np.array([-5.0, 0.0, 0.3]))
    assert np.arctan2(R[1, 0], R[0, 0]) == pytest.approx(np.pi)


def test_no_heading_is_read_and_never_used(no_heading):
    ds = no_heading
    imu = ds.data.imu()
    assert imu.yaw_known is not None and not imu.yaw_known.any()
    assert imu.orientation_at(float(imu.t_s[10])) is None
    gnss, fusion, ukf = _runs(ds)
    tr_g, tr_f, tr_fs, tr_u = gnss.trajectory(), fusion.trajectory(), fusion.trajectory(smoothed=True), ukf.trajectory()
    # the UKF starts from fixes consistent with their own pseudoranges: on this hilly 20 s drive
    # the first 11 of 21 are not
    assert tr_f.available.all() and tr_u.available.sum() >= 0.4 * len(tr_u)
    # zero-delay GNSS over 20 s that start standing: 6.2 m with the hilly physics (issue 14)
    assert pg.evaluate(tr_g, ds.truth).h_mean_m < 8.0
    # 20 s is the UKF's start-up (from 20 m) more than anything: 9.8 m with every AHRS mode
    # (gyro_mag 9.8, near_truth 9.8, none 9.7 m); on the 30 s drive 1.11 / 1.05 / 1.26 m
    assert pg.evaluate(tr_fs, ds.truth).h_mean_m < 2.0 and pg.evaluate(tr_u, ds.truth).h_mean_m < 15.0
    assert ukf.init_info["heading"] == "doppler"          # not the AHRS's yaw
    assert ukf.counts["imu_orientation"] > 0               # its roll and pitch are used
    _turn_published_yaw(ds, np.deg2rad(100.0))
    try:
        gnss_b, fusion_b, ukf_b = _runs(ds)
    finally:
        _turn_published_yaw(ds, -np.deg2rad(100.0))
    for a, b in ((tr_g, gnss_b.trajectory()), (tr_f, fusion_b.trajectory()),
                 (tr_fs, fusion_b.trajectory(smoothed=True)), (tr_u, ukf_b.trajectory())):
        assert np.array_equal(a.available, b.available)
        # 1 cm: Open3D's ICP of the same scan from the same guess differs by millimetres between
        # calls (README, issue 18), which failed 1e-6 in one of four full runs; a yaw the
        # navigators did use moves the estimates by 7-17 cm.
        assert np.allclose(a.pos_ecef_m[a.available], b.pos_ecef_m[b.available], rtol=0.0, atol=0.01)
