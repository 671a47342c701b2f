"""The UKF navigator's AHRS update noise: its floor, or the error the message states."""

import numpy as np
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
