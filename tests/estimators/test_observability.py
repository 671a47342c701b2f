"""Lie-derivative observability of the UKF model (Shetty & Gao S VI-B) for the sensor sets the
pipeline can meet: all sensors, GNSS-denied, map-denied, and the paper's fixed-previous-pose
odometry."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.estimators.observability import (_Model, _gradient, _lie, _qmul, _qrot, _stencil,
                                                  observability)
from pgnss_graph.estimators.ukf import so3_exp

FULL = {"imu", "gnss_dd", "odometry", "city_model", "imu_orientation"}
GNSS_DENIED = {"imu", "odometry", "imu_orientation"}
MAP_DENIED = {"imu", "gnss_dd", "odometry", "imu_orientation"}


def _gap_ok(r) -> None:
    """A clean rank decision: the smallest kept singular value and the largest dropped one are
    many orders apart."""
    kept = r.singular_values[: r.rank]
    dropped = r.singular_values[r.rank:]
    assert kept.min() > 1e-3
    if dropped.size:
        assert dropped.max() < 1e-8


def test_all_sensors_make_every_state_observable():
    r = observability(FULL)
    assert r.dim == 24 and r.rank == 24 and r.fully_observable  # 18 navigation + 6 cloned pose
    assert r.unobservable_blocks == [] and r.unobservable_named == []
    _gap_ok(r)
    assert "fully observable" in r.summary()


def test_gnss_denied_leaves_absolute_position_and_yaw_unobservable():
    r = observability(GNSS_DENIED)
    assert r.rank == r.dim - 4
    assert sorted(r.unobservable_named) == ["translation_e", "translation_n", "translation_u", "yaw"]
    assert r.unexplained == 0
    # which states: all of the position, one heading-like combination of velocity, attitude,
    # IMU offset and the clone; the biases are observable from the odometry and the IMU
    assert r.block_deficiency == {"p": 3, "v": 1, "theta": 1, "b_w": 0, "b_a": 0, "theta_ig": 1,
                                  "clone_p": 3, "clone_theta": 1}
    _gap_ok(r)
    # adding the city model alone restores everything (absolute position, and yaw from it)
    assert observability(GNSS_DENIED | {"city_model"}).fully_observable


def test_map_denied_is_still_observable_with_gnss():
    r = observability(MAP_DENIED)
    assert r.fully_observable and r.rank == 24
    _gap_ok(r)


def test_without_imu_orientation_only_its_offset_is_unobservable():
    r = observability({"imu", "gnss_dd", "odometry"})
    assert r.rank == r.dim - 3 and r.unobservable_blocks == ["theta_ig"]
    assert sorted(r.unobservable_named) == ["imu_offset_x", "imu_offset_y", "imu_offset_z"]


def test_paper_fixed_previous_pose_makes_gnss_denied_look_observable():
    """S VI-B: "the filter states would still be observable with h1, h2 and h5" -- true only
    because S(26)-(27) treat the previous estimate as known."""
    r = observability(GNSS_DENIED, odometry_model="fixed_previous")
    assert r.dim == 18 and r.fully_observable


def test_order_two_lacks_the_tilt_versus_accelerometer_bias_separation():
    """S(35) stops at second order; without GNSS that leaves b_a - R^T g, and the third order
    (rotation after two drift steps) separates tilt from bias."""
    r2 = observability(GNSS_DENIED, max_order=2)
    assert r2.rank == r2.dim - 6 and r2.block_deficiency["b_a"] == 2
    assert r2.unexplained == 2


def test_unknown_and_inconsistent_measurement_sets_are_rejected():
    with pytest.raises(ValueError, match="unknown"):
        observability({"gps"})
    with pytest.raises(ValueError, match="needs the imu"):
        observability({"imu_orientation", "gnss_dd"})


def test_exact_stencils_and_quaternion_kinematics():
    """The building blocks: a stencil of order d differentiates degree-d polynomials exactly;
    R(q) is the rotation of q; the Lie derivative along f1 is the derivative of h along the
    quaternion kinematics q' = q (x) (0, w) / 2, i.e. R' = R [w]x."""
    rng = np.random.default_rng(0)
    for d in (2, 4, 6, 8):
        c, w = _stencil(d)
        coef = rng.normal(size=d + 1)
        p = np.polynomial.Polynomial(coef)
        x0, s = 0.3, 1.0
        assert np.dot(w, p(x0 + c * s)) / s == pytest.approx(p.deriv()(x0), rel=1e-11, abs=1e-11)
    m = _Model(frozenset(GNSS_DENIED), "clone", rng)
    q = m.x0[m.amb["theta"]]
    np.testing.assert_allclose(_qrot(q[None])[0], m.R0["theta"], atol=1e-12)
    # L_{f1_z} of the odometry rotation R_c^T R is R_c^T R [e_z]x
    f1z = dict((n, f) for n, f, _ in m.fields())["f1_z"]
    h2 = dict((n, h) for n, h, _ in m.measurement_functions(frozenset(GNSS_DENIED), "clone"))["odometry_rotation"]
    L = _lie(h2, (f1z,), (4,), m.x0[None], 1.0).reshape(3, 3)
    ez = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(L, m.R0["clone_theta"].T @ m.R0["theta"] @ ez, atol=1e-10)
    # gradients in the tangent chart equal differences of h(R Exp(d)) (right perturbation)
    g = _gradient(h2, (), (), 4, m.x0, 1.0) @ m.T
    eps = 1e-6
    Rc, R = m.R0["clone_theta"], m.R0["theta"]
    num = np.column_stack([((Rc.T @ R @ so3_exp(eps * e)) - (Rc.T @ R @ so3_exp(-eps * e))).ravel() / (2 * eps)
                           for e in np.eye(3)])
    np.testing.assert_allclose(g[:, m.blocks["theta"]], num, atol=1e-8)
    np.testing.assert_allclose(_qmul(q, np.array([1.0, 0, 0, 0])), q)
