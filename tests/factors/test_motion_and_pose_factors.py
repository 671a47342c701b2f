"""Motion, clock, LiDAR-odometry and pose-prior factors: Jacobians and covariance handling."""

import gtsam
import numpy as np
import pytest

from pgnss_graph.factors import keys as K
from pgnss_graph.factors.lidar_odometry import between_error, lidar_odometry_factor
from pgnss_graph.factors.motion import (clock_bias_factor, constant_velocity_error,
                                        constant_velocity_factor, nonholonomic_error,
                                        nonholonomic_factor, wna_covariance)
from pgnss_graph.factors.pose_prior import pose_prior_factor, position_prior_factor, tangent_covariance
from tests.factors.helpers import factor_jacobians, numerical_factor_jacobians

PI = gtsam.Pose3(gtsam.Rot3.Ypr(0.4, 0.03, -0.02), gtsam.Point3(10.0, 5.0, 0.5))
PJ = gtsam.Pose3(gtsam.Rot3.Ypr(0.45, 0.01, 0.02), gtsam.Point3(18.2, 8.9, 0.6))


def _vals():
    v = gtsam.Values()
    v.insert(K.X(0), PI)
    v.insert(K.X(1), PJ)
    v.insert(K.V(0), gtsam.Point3(8.0, 3.5, 0.05))
    v.insert(K.V(1), gtsam.Point3(8.3, 4.0, -0.02))
    v.insert(K.C("G", 0), 1e-4)
    v.insert(K.C("G", 1), 1.0002e-4)
    v.insert(K.D(0), 1.5e-7)
    return v


def _check(f, v, atol=1e-6):
    for a, b in zip(factor_jacobians(f, v), numerical_factor_jacobians(f, v)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=atol)


def test_constant_velocity():
    v = _vals()
    f = constant_velocity_factor(K.X(0), K.V(0), K.X(1), K.V(1), 1.0, 0.5)
    assert f.unwhitenedError(v) == pytest.approx(
        constant_velocity_error(PI, np.array([8.0, 3.5, 0.05]), PJ, np.array([8.3, 4.0, -0.02]), 1.0))
    _check(f, v)
    q = wna_covariance(0.5, 2.0)
    assert np.allclose(q, q.T) and np.all(np.linalg.eigvalsh(q) > 0)


def test_nonholonomic_and_clock():
    v = _vals()
    f = nonholonomic_factor(K.X(0), K.V(0), 0.1)
    assert f.unwhitenedError(v) == pytest.approx(nonholonomic_error(PI, np.array([8.0, 3.5, 0.05])))
    _check(f, v)
    c = clock_bias_factor(K.C("G", 0), K.C("G", 1), K.D(0), 1.0, 1e-20)
    assert c.unwhitenedError(v)[0] == pytest.approx(1.0002e-4 - 1e-4 - 1.5e-7, abs=1e-15)
    _check(c, v, atol=1e-9)


def test_lidar_odometry_is_the_native_between_factor():
    v = _vals()
    t_ij = gtsam.Pose3(gtsam.Rot3.Ypr(0.05, 0.0, 0.0), gtsam.Point3(8.0, 0.5, 0.0))
    cov = np.diag([1e-4, 1e-4, 4e-4, 0.01, 0.01, 0.04])
    cov[3, 4] = cov[4, 3] = 0.005
    f = lidar_odometry_factor(K.X(0), K.X(1), t_ij, cov)
    assert f.unwhitenedError(v) == pytest.approx(between_error(PI, PJ, t_ij), abs=1e-9)
    _check(f, v)
    with pytest.raises(ValueError, match="positive-definite"):
        lidar_odometry_factor(K.X(0), K.X(1), t_ij, -cov)


def test_pose_prior_covariance_is_rotated_into_the_body_frame():
    """The prior's position uncertainty, mapped back to the map frame, is the map covariance."""
    sigma_map = np.array([[4.0, 1.5, 0.0], [1.5, 1.0, 0.0], [0.0, 0.0, 9.0]])
    f = pose_prior_factor(K.X(0), PI, sigma_map, np.deg2rad([1.0, 1.0, 3.0]))
    v = gtsam.Values()
    v.insert(K.X(0), PI)
    g = gtsam.NonlinearFactorGraph()
    g.add(f)
    cov_tangent = gtsam.Marginals(g, v).marginalCovariance(K.X(0))
    r = PI.rotation().matrix()
    np.testing.assert_allclose(r @ cov_tangent[3:, 3:] @ r.T, sigma_map, atol=1e-9)
    np.testing.assert_allclose(np.sqrt(np.diag(cov_tangent[:3, :3])), np.deg2rad([1.0, 1.0, 3.0]))
    # The native position prior does the same rotation inside its Jacobian.
    g2 = gtsam.NonlinearFactorGraph()
    g2.add(position_prior_factor(K.X(0), PI.translation(), sigma_map))
    g2.add(gtsam.PriorFactorPose3(K.X(0), PI, gtsam.noiseModel.Diagonal.Sigmas(
        np.array([0.01, 0.01, 0.01, 1e3, 1e3, 1e3]))))
    cov2 = gtsam.Marginals(g2, v).marginalCovariance(K.X(0))
    np.testing.assert_allclose(r @ cov2[3:, 3:] @ r.T, sigma_map, rtol=1e-4, atol=1e-4)
    assert tangent_covariance(np.eye(3), sigma_map, np.ones(3))[3:, 3:] == pytest.approx(sigma_map)
