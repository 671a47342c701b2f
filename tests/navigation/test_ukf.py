"""The UKF navigator's AHRS update noise: its floor, or the error the message states; the
odometry gate's lock-out rule."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pgnss_graph.datasets.rosbag_source import ImuSeries
from pgnss_graph.datasets.ros_messages import gps_to_unix_ns
from pgnss_graph.sensors.imu import ImuStream

T0_S = 1.4e9


def _series(yaw_var_rad2: float, n: int = 20) -> ImuSeries:
    t = np.arange(n) * 0.01
    q = Rotation.from_euler("ZYX", np.column_stack([np.full(n, 1.2), np.full(n, 0.03), np.full(n, -0.02)])).as_quat()
    var = np.tile([1e-4, 1e-4, yaw_var_rad2], (n, 1))
    return ImuSeries(np.array([gps_to_unix_ns(T0_S + x) for x in t], np.int64), q, np.zeros((n, 3)),
                     np.tile([0.0, 0.0, 9.81], (n, 1)), var)


def test_ukf_takes_the_larger_of_its_floor_and_the_stated_error():
    from types import SimpleNamespace

    from pgnss_graph.navigation.ukf import UkfNavigator

    nav = UkfNavigator.__new__(UkfNavigator)
    nav.imu = ImuStream.from_series(_series(1e-3))
    nav.s = SimpleNamespace(orientation_sigma_rad=(0.02, 0.02, 0.05))
    nav.rot_cov = np.diag(np.array(nav.s.orientation_sigma_rad) ** 2)
    cov = nav._orientation_cov(T0_S + 0.1)
    assert np.allclose(np.sqrt(np.diag(cov)), [0.02, 0.02, 0.05])  # stated 0.01, 0.01, 0.032
    nav.imu = ImuStream.from_series(_series(9e-3))
    assert np.allclose(np.sqrt(np.diag(nav._orientation_cov(T0_S + 0.1))), [0.02, 0.02, np.sqrt(9e-3)])


def _refusal_runs(nav) -> list[int]:
    """Lengths of the runs of odometry intervals the filter's own prediction refused."""
    runs, cur = [], 0
    for r in nav.records:
        v = r.odometry_verdict
        if v is not None and "filter's prediction" in v.reason:
            cur += 1
        elif r.odometry is not None or v is not None:
            runs, cur = (runs + [cur]) if cur else runs, 0
    return runs + ([cur] if cur else [])


@pytest.mark.slow
@pytest.mark.parametrize("lockout", [3, None])
def test_a_filter_whose_prediction_refuses_every_interval_is_not_locked_out(lockout):
    """family_midtown (a consumer IMU, a LiDAR that sees little wall, no city-model match
    accepted): from its start the UKF's prediction contradicted nearly every odometry interval
    (69 of 76 refused) and it coasted 130 m off, the intervals that would have corrected it
    refused. With ``odometry_lockout_after`` (3: one more than the longest run of refusals on
    the calibration canyons) the fourth interval in a row is applied ungated: measured 2.27 m
    mean over the drive against 51.96 m without the rule."""
    import pgnss_graph as pg

    ds = pg.load_dataset(pg.config_path("run_family_midtown.yaml"))
    lid = ds.recorded_lidar()
    u = pg.ukf(ds, lidar=lid)
    u.s = u.s.model_copy(update={"odometry_lockout_after": lockout})
    u.run(ds.recorded_events(lid))
    err = pg.evaluate(u.trajectory(), ds.truth).h_mean_m
    if lockout is None:  # the failure the rule mends, still there without it
        assert err > 20.0 and max(_refusal_runs(u), default=0) > 20
    else:
        assert err < 5.0 and max(_refusal_runs(u), default=0) <= lockout
