"""The IMU stream's AHRS orientation: a sample without heading (huge yaw variance in its
message) gives its roll and pitch only, with the caller's yaw, or nothing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pgnss_graph.datasets.rosbag_source import ImuSeries
from pgnss_graph.datasets.ros_messages import gps_to_unix_ns
from pgnss_graph.sensors.imu import UNKNOWN_YAW_VAR_RAD2, ImuStream, with_yaw_of

T0_S = 1.4e9


def _series(yaw_var_rad2: float | None, n: int = 20) -> ImuSeries:
    t = np.arange(n) * 0.01
    q = Rotation.from_euler("ZYX", np.column_stack([np.full(n, 1.2), np.full(n, 0.03), np.full(n, -0.02)])).as_quat()
    var = None if yaw_var_rad2 is None else np.tile([1e-4, 1e-4, yaw_var_rad2], (n, 1))
    return ImuSeries(np.array([gps_to_unix_ns(T0_S + x) for x in t], np.int64), q, np.zeros((n, 3)),
                     np.tile([0.0, 0.0, 9.81], (n, 1)), var)


def test_a_stated_heading_is_used_as_it_is():
    for var in (None, 1e-3, 0.9 * UNKNOWN_YAW_VAR_RAD2):
        s = ImuStream.from_series(_series(var))
        assert s.yaw_known is None
        R = s.orientation_at(T0_S + 0.1)
        assert Rotation.from_matrix(R).as_euler("ZYX")[0] == pytest.approx(1.2)
        assert np.array_equal(s.orientation_at(T0_S + 0.1, yaw_from=np.eye(3)), R)  # untouched


def test_without_heading_only_roll_and_pitch_are_handed_out():
    s = ImuStream.from_series(_series(1.0e4))
    assert s.yaw_known is not None and not s.yaw_known.any()
    assert s.orientation_at(T0_S + 0.1) is None  # no yaw from the caller: nothing
    mine = Rotation.from_euler("ZYX", [-2.0, 0.1, 0.1]).as_matrix()
    R = s.orientation_at(T0_S + 0.1, yaw_from=mine)
    assert Rotation.from_matrix(R).as_euler("ZYX") == pytest.approx([-2.0, 0.03, -0.02])
    R_s, known = s.orientation_sample(T0_S + 0.1)
    assert not known and Rotation.from_matrix(R_s).as_euler("ZYX")[0] == pytest.approx(1.2)
    # slices, appends and drops carry the flag
    a, b = s.slice(T0_S - 1.0, T0_S + 0.095), s.slice(T0_S + 0.095, T0_S + 1.0)
    live = ImuStream.empty()
    live.append(a)
    live.append(b)
    assert len(live) == len(s) and not live.yaw_known.any()
    live.drop_before(T0_S + 0.05)
    assert live.yaw_known.size == len(live) and live.orientation_at(T0_S + 0.1) is None


def test_with_yaw_of_keeps_the_tilt_exactly():
    rng = np.random.default_rng(0)
    for _ in range(20):
        ypr = rng.uniform([-np.pi, -0.5, -0.5], [np.pi, 0.5, 0.5])
        yaw = rng.uniform(-np.pi, np.pi)
        R = with_yaw_of(Rotation.from_euler("ZYX", ypr).as_matrix(), Rotation.from_euler("Z", yaw).as_matrix())
        assert Rotation.from_matrix(R).as_euler("ZYX") == pytest.approx([yaw, ypr[1], ypr[2]], abs=1e-12)


def test_the_stated_orientation_error_travels_with_its_sample():
    s = ImuStream.from_series(_series(4e-3))
    sig = s.stated_sigma_rad(T0_S + 0.1)
    assert np.allclose(sig, np.sqrt([1e-4, 1e-4, 4e-3]))
    # Through a live stream built slice by slice, and none where a message states none.
    live = ImuStream.empty()
    live.append(s.slice(T0_S - 1, T0_S + 0.05))
    live.append(s.slice(T0_S + 0.05, T0_S + 1))
    assert np.allclose(live.stated_sigma_rad(T0_S + 0.1), sig)
    assert ImuStream.from_series(_series(None)).stated_sigma_rad(T0_S + 0.1) is None
    assert s.stated_sigma_rad(T0_S + 5.0) is None  # beyond the samples

