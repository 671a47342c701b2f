"""Pseudorange, Doppler and double-difference factors: errors, Jacobians, native equivalence."""

import gtsam
import numpy as np
import pytest

from pgnss_graph.factors import keys as K
from pgnss_graph.factors.double_difference import (dd_covariance, dd_error, double_difference_factor,
                                                   single_difference_factor)
from pgnss_graph.factors.doppler import doppler_error, doppler_factor
from pgnss_graph.factors.geometry import ecef_T_enu
from pgnss_graph.factors.pseudorange import (custom_pseudorange_factor, pseudorange_error,
                                             pseudorange_factor)
from pgnss_graph.frames import EnuFrame, geodetic_to_ecef
from pgnss_graph.gnss.constants import C_M_S
from tests.factors.helpers import factor_jacobians, numerical_factor_jacobians

FRAME = EnuFrame.at(geodetic_to_ecef(np.deg2rad(22.3), np.deg2rad(114.17), 5.0))
T_E = ecef_T_enu(FRAME)
LEVER = np.array([-0.3, 0.1, 1.45])
POSE = gtsam.Pose3(gtsam.Rot3.Ypr(0.7, 0.02, -0.03), gtsam.Point3(120.0, -40.0, 0.6))
SATS = FRAME.to_ecef(np.array([[1.2e7, 1.5e7, 1.8e7], [-1.9e7, 4e6, 1.4e7], [3e6, -2.1e7, 1.1e7],
                               [1e7, 1e7, 2.2e7]]))
SAT_VEL = np.array([[1200.0, -2500.0, 900.0], [-300.0, 2800.0, 1500.0], [2000.0, 100.0, -2600.0],
                    [-800.0, -900.0, 3000.0]])


def _values(clk=2.5e-5, vel=(3.0, -1.0, 0.1), drift=1.2e-7):
    v = gtsam.Values()
    v.insert(K.X(0), POSE)
    v.insert(K.C("G", 0), clk)
    v.insert(K.V(0), gtsam.Point3(*vel))
    v.insert(K.D(0), drift)
    return v


@pytest.mark.parametrize("i", range(4))
def test_native_pseudorange_equals_the_model_and_its_jacobians(i):
    v = _values()
    noise = gtsam.noiseModel.Isotropic.Sigma(1, 2.0)
    pr = 2.23e7 + 100.0 * i
    native = pseudorange_factor(K.X(0), K.C("G", 0), pr, SATS[i], 1e-4, LEVER, T_E, noise)
    custom = custom_pseudorange_factor(K.X(0), K.C("G", 0), pr, SATS[i], 1e-4, LEVER, T_E, noise)
    ref = pseudorange_error(POSE, 2.5e-5, pr, SATS[i], 1e-4, LEVER, T_E)
    assert native.unwhitenedError(v) == pytest.approx(ref, abs=1e-6)
    assert custom.unwhitenedError(v) == pytest.approx(ref, abs=1e-6)
    num = numerical_factor_jacobians(native, v)
    for a, b, c in zip(factor_jacobians(native, v), factor_jacobians(custom, v), num):
        np.testing.assert_allclose(a, c, rtol=1e-5, atol=1e-3)
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-6)


def test_doppler_jacobians_and_native_equivalence():
    v = _values()
    noise = gtsam.noiseModel.Isotropic.Sigma(1, 0.1)
    f = doppler_factor(K.X(0), K.V(0), K.D(0), -1234.5, SATS[0], SAT_VEL[0], 3e-12, LEVER, T_E, noise)
    ref = doppler_error(POSE, np.array([3.0, -1.0, 0.1]), 1.2e-7, -1234.5, SATS[0], SAT_VEL[0], 3e-12,
                        LEVER, T_E)
    assert f.unwhitenedError(v) == pytest.approx(ref, abs=1e-9)
    for a, b in zip(factor_jacobians(f, v), numerical_factor_jacobians(f, v)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    # GTSAM's native DopplerFactor (ECEF velocity, drift = clock difference / dt) gives the same
    # pseudorange-rate error when fed the same quantities.
    p_ant = T_E.transformFrom(POSE.transformFrom(LEVER))
    v_ecef = T_E.rotation().matrix() @ np.array([3.0, -1.0, 0.1])
    lam = C_M_S / 1575.42e6
    dt = 1.0
    native = gtsam.DopplerFactor(1, 2, 3, 1234.5 / lam, lam, SATS[0], SAT_VEL[0], p_ant, dt, 3e-12, noise)
    vn = gtsam.Values()
    vn.insert(1, gtsam.Point3(*v_ecef))
    vn.insert(2, 0.0)
    vn.insert(3, 1.2e-7 * dt)
    e_native = native.unwhitenedError(vn)[0]
    # Both in m/s: the measured Doppler (Hz) is the negative range rate over lambda.
    assert e_native == pytest.approx(ref[0], abs=1e-3)


def test_single_differences_with_free_clock_equal_the_dense_double_difference():
    """Eliminating the per-epoch clock difference leaves exactly the DD information."""
    rng = np.random.default_rng(3)
    n = 4
    sd = 2.2e7 + rng.uniform(-1e3, 1e3, n)
    clk = rng.uniform(-1e-4, 1e-4, n)
    var_u, var_b = rng.uniform(1.0, 9.0, n), rng.uniform(0.1, 0.5, n)
    v = gtsam.Values()
    v.insert(K.X(0), POSE)
    v.insert(K.K("G", 0), 3e-6)
    g_sd = gtsam.NonlinearFactorGraph()
    for s in range(n):
        g_sd.add(single_difference_factor(K.X(0), K.K("G", 0), sd[s], SATS[s], clk[s], LEVER, T_E,
                                          np.sqrt(var_u[s] + var_b[s])))
    ref = 2
    f_dd = double_difference_factor(K.X(0), sd, SATS, clk, var_u, var_b, LEVER, T_E, ref)
    # DD error and Jacobian.
    assert f_dd.unwhitenedError(v) == pytest.approx(dd_error(POSE, sd, SATS, clk, LEVER, T_E, ref), abs=1e-6)
    for a, b in zip(factor_jacobians(f_dd, v), numerical_factor_jacobians(f_dd, v)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-3)
    # Information on the pose after eliminating the clock difference from the SD graph.
    lin_sd = g_sd.linearize(v)
    ordering = gtsam.Ordering()
    ordering.push_back(K.K("G", 0))
    _, marg = lin_sd.eliminatePartialSequential(ordering)
    h_sd, b_sd = marg.hessian()
    lin_dd = gtsam.NonlinearFactorGraph()
    lin_dd.add(f_dd)
    h_dd, b_dd = lin_dd.linearize(v).hessian()
    np.testing.assert_allclose(h_sd, h_dd, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(b_sd, b_dd, rtol=1e-8, atol=1e-6)
    assert np.linalg.matrix_rank(dd_covariance(var_u, var_b, ref)) == n - 1
