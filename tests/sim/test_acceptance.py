"""Acceptance of the simulator, checked with independent tools (slow: run by CI).

- RTKLIB (rnx2rtkp's postpos through pyrtklib) on the open-sky scenario: single point <= 3 m,
  DGPS <= 1 m (2-D mean); on the default urban canyon its single point is >= 3x worse.
- The default canyon: >= 20 % of tracked signals NLOS, excess delays from a few metres to
  beyond 50 m, every LiDAR frame >= 20,000 points.
- KISS-ICP over the simulated frames drifts < 2 % of the distance driven (horizontally).
"""

import numpy as np
import pytest

from pgnss_graph.evaluation.metrics import evaluate
from pgnss_graph.evaluation.trajectory_io import read_trajectory
from pgnss_graph.sim.scenario import CONFIG_DIR, load_scenario
from pgnss_graph.sim.simulate import simulate
from tests.rtklib_tools import rtklib_postpos

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def open_sky(tmp_path_factory):
    out = tmp_path_factory.mktemp("open") / "ds"
    simulate(load_scenario(CONFIG_DIR / "open_sky.yaml"), out)
    return out


@pytest.fixture(scope="module")
def urban(tmp_path_factory):
    out = tmp_path_factory.mktemp("urban") / "ds"
    summary = simulate(load_scenario(CONFIG_DIR / "urban_canyon.yaml"), out)
    return out, summary


def _rtk(d, tmp_path, mode):
    pos = rtklib_postpos(tmp_path / f"{mode}.pos", d / "rover.obs", [d / "nav.rnx"],
                         d / "base.obs" if mode == "dgps" else None, mode=mode)
    return evaluate(read_trajectory(pos), read_trajectory(d / "truth.csv"))


def test_open_sky_rtklib_single_point_and_dgps(open_sky, tmp_path):
    spp = _rtk(open_sky, tmp_path, "single")
    dgps = _rtk(open_sky, tmp_path, "dgps")
    assert spp.availability > 0.95 and spp.h_mean_m <= 3.0
    assert dgps.availability > 0.95 and dgps.h_mean_m <= 1.0


def test_urban_canyon_is_hard(urban, open_sky, tmp_path):
    out, summary = urban
    assert 240 <= summary.duration_s <= 420  # about five minutes
    assert summary.nlos_share >= 0.20
    assert summary.excess_p05_m < 8.0 and summary.excess_max_m > 50.0
    assert summary.min_points_per_frame >= 20_000
    urban_spp = _rtk(out, tmp_path, "single")
    open_spp = _rtk(open_sky, tmp_path, "single")
    assert urban_spp.h_mean_m >= 3.0 * open_spp.h_mean_m


def test_kiss_icp_drift_on_the_short_drive(tmp_path):
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    from pgnss_graph.datasets.ros_messages import unix_ns_to_gps
    from pgnss_graph.datasets.rosbag_source import iter_pointclouds

    out = tmp_path / "short"
    sc = load_scenario(CONFIG_DIR / "short_test.yaml")
    sc.traffic.n_buses = sc.traffic.n_cars = 0
    simulate(sc, out)
    cfg = load_config(None)
    cfg.data.max_range, cfg.data.min_range = sc.lidar.max_range_m, sc.lidar.min_range_m
    odo = KissICP(cfg)
    est, stamps = [], []
    for fr in iter_pointclouds(out / "sensors"):
        odo.register_frame(fr.points, fr.time_s * sc.lidar.rate_hz)
        est.append(odo.last_pose[:3, 3].copy())
        stamps.append(unix_ns_to_gps(fr.stamp_ns) + 0.5 / sc.lidar.rate_hz)  # deskewed to mid-sweep
    tum = np.loadtxt(out / "truth.tum")
    from scipy.spatial.transform import Rotation

    def lidar_pose(t):
        q = Rotation.from_quat(tum[np.argmin(np.abs(tum[:, 0] - t)), 4:8]).as_matrix()
        p = np.array([np.interp(t, tum[:, 0], tum[:, k]) for k in (1, 2, 3)])
        return q, p + q @ np.array(sc.extrinsics.lidar_translation_m)

    r0, p0 = lidar_pose(stamps[0])
    truth = np.array([r0.T @ (lidar_pose(t)[1] - p0) for t in stamps])
    est = np.array(est)
    dist = np.sum(np.linalg.norm(np.diff(truth, axis=0), axis=1))
    assert dist > 100.0
    # Horizontal drift (the geometry, time-stamp and extrinsics check). KISS-ICP's height/pitch
    # drifts more on 32-beam scans of planar facades (a known limitation of its point-to-point
    # registration with sparse beams, PRBonn/kiss-icp#128, #240); it is bounded separately.
    assert np.linalg.norm((est[-1] - truth[-1])[:2]) / dist < 0.02
    assert np.linalg.norm(est[-1] - truth[-1]) / dist < 0.035
