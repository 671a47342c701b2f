"""Preintegrated IMU between epochs: the native ImuFactor on samples of a constructed motion."""

from __future__ import annotations

from types import SimpleNamespace

import gtsam
import numpy as np
import pytest

from pgnss_graph.estimators.gnss_graph import GnssGraphBuilder
from pgnss_graph.estimators.settings import GraphSettings
from pgnss_graph.factors import keys as K
from pgnss_graph.factors.imu import GRAVITY_M_S2, ImuNoise, ImuStream, imu_params, preintegrate
from pgnss_graph.frames import EnuFrame

V_M_S, W_RAD_S, RATE_HZ = 8.0, 0.2, 100.0


def _circle(t):
    """Body on a circle at constant speed and yaw rate: pose and ENU velocity at time t."""
    yaw = W_RAD_S * t
    r = V_M_S / W_RAD_S
    p = np.array([r * np.sin(yaw), r * (1 - np.cos(yaw)), 0.0])
    v = V_M_S * np.array([np.cos(yaw), np.sin(yaw), 0.0])
    return gtsam.Pose3(gtsam.Rot3.Yaw(yaw), gtsam.Point3(*p)), v


def _stream(t0=0.0, t1=3.0):
    t = np.arange(t0, t1 + 1e-9, 1.0 / RATE_HZ)
    # constant in the body frame: centripetal v*w along +y, gravity reaction +z
    acc = np.tile([0.0, V_M_S * W_RAD_S, GRAVITY_M_S2], (t.size, 1))
    gyr = np.tile([0.0, 0.0, W_RAD_S], (t.size, 1))
    return ImuStream(t, acc, gyr)


def test_imu_factor_vanishes_on_the_true_motion():
    s = _stream()
    noise = ImuNoise()
    pim = preintegrate(s, 0.5, 1.5, imu_params(noise))
    assert pim.deltaTij() == pytest.approx(1.0, abs=1e-9)
    f = gtsam.ImuFactor(K.X(0), K.V(0), K.X(1), K.V(1), K.B(0), pim)
    vals = gtsam.Values()
    for k, t in enumerate((0.5, 1.5)):
        T, v = _circle(t)
        vals.insert(K.X(k), T)
        vals.insert(K.V(k), v)
    vals.insert(K.B(0), gtsam.imuBias.ConstantBias())
    e = f.unwhitenedError(vals)
    assert np.abs(e[:3]).max() < 1e-6 and np.abs(e[3:6]).max() < 2e-3 and np.abs(e[6:]).max() < 2e-3
    # a 0.5 m position error at the end is seen (the factor is informative)
    T1, v1 = _circle(1.5)
    vals.update(K.X(1), T1.compose(gtsam.Pose3(gtsam.Rot3(), gtsam.Point3(0.5, 0, 0))))
    assert np.abs(f.unwhitenedError(vals)[3:6]).max() > 0.4


def test_intervals_are_clipped_to_the_states_not_the_samples():
    s = _stream()
    p = imu_params(ImuNoise())
    assert preintegrate(s, 0.005, 0.997, p).deltaTij() == pytest.approx(0.992, abs=1e-9)


def test_coverage_and_gaps():
    s = _stream(0.0, 2.0)
    assert s.covers(0.2, 1.8, 0.1) and not s.covers(0.2, 2.5, 0.1)
    gap = ImuStream(np.r_[s.t_s[:50], s.t_s[80:]], np.r_[s.acc_m_s2[:50], s.acc_m_s2[80:]],
                    np.r_[s.gyro_rad_s[:50], s.gyro_rad_s[80:]])
    assert not gap.covers(0.2, 1.8, 0.1) and gap.covers(1.0, 1.8, 0.1)


def test_from_series_applies_the_extrinsic():
    R = gtsam.Rot3.Yaw(np.pi / 2).matrix()
    series = SimpleNamespace(stamp_ns=np.array([2_000_000_000, 1_000_000_000]),
                             acc_m_s2=np.array([[1.0, 0, 0], [0, 1.0, 0]]),
                             gyro_rad_s=np.zeros((2, 3)), quat_xyzw=np.full((2, 4), np.nan))
    st = ImuStream.from_series(series, R)
    assert np.allclose(np.diff(st.t_s), 1.0)               # sorted by time, UTC ns -> GPS s
    assert st.R_w_body is None                             # no orientation in the messages
    assert np.allclose(st.acc_m_s2, [[-1.0, 0, 0], [0, 1.0, 0]])  # R @ a, reordered


def test_builder_uses_the_imu_where_it_covers_and_chains_the_bias():
    frame = EnuFrame.at_geodetic(np.deg2rad(22.3), np.deg2rad(114.2), 5.0)
    s = _stream(0.0, 2.0)
    b = GnssGraphBuilder(GraphSettings(), frame, np.zeros(3), ["G"], imu=s, imu_noise=ImuNoise())
    g0 = b.motion_factors(0, 1, 1.0, 0.0)
    g1 = b.motion_factors(1, 2, 1.0, 1.0)
    g2 = b.motion_factors(2, 3, 1.0, 2.0)  # beyond the samples: constant velocity instead
    names = [[type(g.at(i)).__name__ for i in range(g.size())] for g in (g0, g1, g2)]
    assert names[0] == ["ImuFactor", "PriorFactorConstantBias"]
    assert names[1] == ["ImuFactor", "BetweenFactorConstantBias"]
    assert "BetweenFactorConstantBias" not in names[2] and "ImuFactor" in names[2]  # the CV model's
    assert g1.at(1).keys() == [K.B(0), K.B(1)]
