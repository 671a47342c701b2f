"""The reference UKF (Shetty & Gao S VI): the unscented machinery against a linear Kalman filter,
rotation averaging, covariance monotonicity of every update, the DD model against the factor's
own error function, and NEES consistency on a constructed IMU + LiDAR + GNSS run."""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np
import pytest
from scipy.linalg import block_diag

from pgnss_graph.datasets.ros_messages import gps_to_unix_ns
from pgnss_graph.datasets.rosbag_source import ImuSeries
from pgnss_graph.navigation.events import GnssEvent
from pgnss_graph.navigation.lidar import LidarEpoch
from pgnss_graph.navigation.matching import PriorMatch
from pgnss_graph.navigation.settings import NavigatorSettings
from pgnss_graph.navigation.sources import replay
from pgnss_graph.navigation.ukf import UkfNavigator
from pgnss_graph.platform import Platform
from pgnss_graph.sensors.imu import ImuStream
from pgnss_graph.estimators.ukf import (GRAVITY_ENU_M_S2, SigmaPointFilter, State, StateBatch, Ukf,
                                        UkfSettings, clone_pose_of, differenced_model, earth_rate_enu,
                                        pose_of, rotation_mean, so3_exp, so3_log, vector_layout)
from pgnss_graph.evaluation.consistency import nees, nees_band
from pgnss_graph.factors.double_difference import dd_covariance, dd_error
from pgnss_graph.factors.geometry import ecef_T_enu
from pgnss_graph.factors.lidar_odometry import between_error
from pgnss_graph.gnss.constants import C_M_S
from pgnss_graph.gnss.epochs import GnssEpoch
from pgnss_graph.gnss.geometry import geometric_range_m
from pgnss_graph.lidar.odometry import RelativePose
from pgnss_graph.sim.synthetic_gnss import FRAME, LEVER_ARM_M

T_E = ecef_T_enu(FRAME)
SYSTEMS = ["G", "C"]
_AZEL = [(0, 80), (60, 40), (130, 25), (200, 55), (290, 30), (20, 35), (170, 60), (250, 20), (330, 65)]
_SYS = np.array(["G"] * 5 + ["C"] * 4)


# ---------------------------------------------------------------------------------------------
# 1. Linear-Gaussian: the unscented filter is the Kalman filter
# ---------------------------------------------------------------------------------------------
def test_linear_gaussian_ukf_equals_kalman_filter():
    """Constant velocity in 2-D with position measurements (filterpy's classic check): the
    sigma-point predict/update reproduce the KF mean and covariance exactly."""
    rng = np.random.default_rng(0)
    dt, q, r = 0.5, 0.3, 0.8
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    G = np.array([[dt**2 / 2, 0], [0, dt**2 / 2], [dt, 0], [0, dt]])
    Q = q * G @ G.T + 1e-9 * np.eye(4)
    H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    R = np.array([[r, 0.2], [0.2, 1.5 * r]])
    x0, P0 = np.array([1.0, -2.0, 0.5, 0.3]), np.diag([4.0, 4.0, 1.0, 1.0])
    lay = vector_layout(4)
    for alpha, beta, kappa in [(0.5, 2.0, 0.0), (1e-3, 2.0, 0.0), (1.0, 0.0, -1.0)]:
        ukf = SigmaPointFilter(lay, State(lay, x0.copy(), np.zeros((0, 3, 3))), P0, alpha, beta, kappa)
        x, P = x0.copy(), P0.copy()
        for _ in range(15):
            ukf.predict(lambda X: StateBatch(lay, X.vec @ F.T, X.rots), Q)
            x, P = F @ x, F @ P @ F.T + Q
            np.testing.assert_allclose(ukf.x.vec, x, atol=1e-8, rtol=1e-8)
            np.testing.assert_allclose(ukf.P, P, atol=1e-8, rtol=1e-8)
            z = H @ x + rng.normal(0, 1.0, 2)
            info = ukf.update(lambda s: H @ s.vec, z, R)
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            nu = z - H @ x
            x, P = x + K @ nu, (np.eye(4) - K @ H) @ P
            np.testing.assert_allclose(info.S, S, atol=1e-8, rtol=1e-8)
            assert info.nis == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-8, abs=1e-8)
            np.testing.assert_allclose(ukf.x.vec, x, atol=1e-8, rtol=1e-8)
            np.testing.assert_allclose(ukf.P, P, atol=1e-8, rtol=1e-8)


def test_gate_rejects_an_outlier_and_leaves_the_state_alone():
    lay = vector_layout(2)
    f = SigmaPointFilter(lay, State(lay, np.zeros(2), np.zeros((0, 3, 3))), np.eye(2))
    info = f.update(lambda s: s.vec, np.array([30.0, 0.0]), np.eye(2), gate_probability=0.999)
    assert not info.accepted and info.nis == pytest.approx(450.0)
    np.testing.assert_array_equal(f.x.vec, 0.0)
    np.testing.assert_array_equal(f.P, np.eye(2))


# ---------------------------------------------------------------------------------------------
# 5. Rotations: averaging and the manifold sigma points
# ---------------------------------------------------------------------------------------------
def test_rotation_mean_of_constructed_sets():
    rng = np.random.default_rng(1)
    M = so3_exp(np.array([0.4, -1.1, 2.0]))
    # symmetric spread around M with the unscented weights (negative centre weight): mean is M
    d = 0.3 * rng.standard_normal((5, 3))
    Rs = np.concatenate([[M @ so3_exp(np.zeros(3))], M @ so3_exp(d), M @ so3_exp(-d)])
    w = np.concatenate([[-2.0], np.full(10, 0.3)])
    np.testing.assert_allclose(rotation_mean(Rs, w, R0=np.eye(3)), M, atol=1e-12)
    # rotations about one axis commute: the mean is the weighted mean angle (beyond 90 deg spread)
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    ang = np.array([-0.9, 0.1, 0.7, 1.4])
    wa = np.array([0.1, 0.2, 0.3, 0.4])
    Rs = so3_exp(ang[:, None] * axis) @ M
    Rs = M @ so3_exp(ang[:, None] * axis)
    np.testing.assert_allclose(rotation_mean(Rs, wa), M @ so3_exp((wa @ ang) * axis), atol=1e-12)
    # a generic set: the result is the fixed point sum w Log(M^T R_i) = 0, not the chordal mean
    Rs = so3_exp(0.8 * rng.standard_normal((7, 3)))
    wg = rng.uniform(0.1, 1.0, 7)
    wg /= wg.sum()
    Mg = rotation_mean(Rs, wg)
    np.testing.assert_allclose(wg @ so3_log(np.einsum("ji,njk->nik", Mg, Rs)), 0.0, atol=1e-10)


def test_sigma_points_of_the_attitude_recover_mean_and_covariance():
    """The predicted distribution of an identity propagation is the prior, rotations included."""
    ukf = _ukf(P=_random_cov(18, seed=2, scale=0.05))
    x0, P0 = ukf.x.copy(), ukf.P.copy()
    SigmaPointFilter.predict(ukf, lambda X: X, np.zeros((18, 18)))
    np.testing.assert_allclose(ukf.x.vec, x0.vec, atol=1e-12)
    np.testing.assert_allclose(ukf.x.rots, x0.rots, atol=1e-10)
    # Log(R^T R Exp(d)) = d exactly, so the tangent covariance comes back exactly as well
    np.testing.assert_allclose(ukf.P, P0, atol=1e-10)


def test_imu_prediction_of_a_static_body_stays_put():
    s = UkfSettings(gyro_noise_rad_s_sqrt_hz=1e-9, gyro_bias_rw_rad_s2_sqrt_hz=1e-12,
                    accel_bias_rw_m_s3_sqrt_hz=1e-12)
    R0 = gtsam.Rot3.Ypr(0.3, 0.02, -0.01).matrix()
    ukf = Ukf(s, np.array([1.0, 2.0, 0.5]), np.zeros(3), R0, P0=np.eye(18) * 1e-14)
    f = R0.T @ (-GRAVITY_ENU_M_S2)
    for _ in range(100):
        ukf.predict(0.01, np.zeros(3), f)
    np.testing.assert_allclose(ukf.p, [1.0, 2.0, 0.5], atol=1e-9)
    np.testing.assert_allclose(ukf.v, 0.0, atol=1e-9)
    # the process noise grew the position covariance as white-noise acceleration over 1 s
    qa = s.accel_noise_m_s2_sqrt_hz**2
    np.testing.assert_allclose(ukf.block_cov("p"), qa / 3 * np.eye(3), rtol=1e-3, atol=1e-3 * qa)
    np.testing.assert_allclose(ukf.block_cov("v"), qa * np.eye(3), rtol=1e-3, atol=1e-3 * qa)


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------
def _random_cov(n: int, seed: int, scale: float) -> np.ndarray:
    a = np.random.default_rng(seed).standard_normal((n, n))
    return scale**2 * (a @ a.T / n + 0.2 * np.eye(n))


def _ukf(P: np.ndarray | None = None, settings: UkfSettings | None = None) -> Ukf:
    return Ukf(settings or UkfSettings(), np.array([10.0, -5.0, 0.5]), np.array([3.0, 1.0, 0.0]),
               gtsam.Rot3.Ypr(0.4, 0.03, -0.02).matrix(), np.full(3, 1e-3), np.full(3, 0.01),
               so3_exp(np.array([0.01, -0.02, 0.05])), P)


def _epoch(ant_enu: np.ndarray, k: int, rng: np.random.Generator, sd_sigma: float = 0.5,
           t_s: float = 0.0, spp_sigma: float = 3.0) -> GnssEpoch:
    """Nine satellites (five GPS, four BeiDou) with single differences (clock difference per
    constellation + noise) and pseudoranges (rover clock), generated with the exact ranges."""
    ant = FRAME.to_ecef(ant_enu)
    sats = []
    for az, el in _AZEL:
        a, h = np.deg2rad(az + 0.2 * k), np.deg2rad(el)
        sats.append(FRAME.to_ecef(ant_enu + 2.05e7 * np.array([np.sin(a) * np.cos(h), np.cos(a) * np.cos(h),
                                                                np.sin(h)])))
    sats = np.array(sats)
    m = len(sats)
    rng_m, _ = geometric_range_m(sats, ant)
    sat_clk = rng.uniform(-1e-4, 1e-4, m)
    clk = np.where(_SYS == "G", 1e-4, 1.3e-4)
    kdiff = np.where(_SYS == "G", 3e-6, -2e-6)  # rover-minus-base clock difference
    pr = rng_m + C_M_S * (clk - sat_clk) + 0.5 * rng.standard_normal(m)
    sd = rng_m - C_M_S * sat_clk + C_M_S * kdiff + sd_sigma * rng.standard_normal(m)
    el = np.deg2rad([e for _, e in _AZEL])
    return GnssEpoch(
        index=k, t_s=t_s, sat=np.array([f"{s}{i:02d}" for i, s in enumerate(_SYS)]), system=_SYS.copy(),
        pr_m=pr, pr_sigma_m=np.full(m, 0.5), sat_pos_ecef_m=sats, sat_vel_ecef_m_s=np.zeros((m, 3)),
        sat_clk_s=sat_clk, sat_clk_drift_s_s=np.zeros(m), rate_m_s=np.full(m, np.nan),
        rate_sigma_m_s=np.full(m, 0.1), wavelength_m=np.full(m, 0.19), el_rad=el, az_rad=np.zeros(m),
        cn0_dbhz=np.full(m, 45.0), spp_ecef_m=ant + rng.normal(0, spp_sigma, 3),
        spp_clock_s={"G": 1e-4, "C": 1.3e-4}, sd_m=sd, sd_sigma_m=np.full(m, sd_sigma),
        correction_m=np.zeros(m), rec_index=np.arange(m))


# ---------------------------------------------------------------------------------------------
# 3. The DD update predicts exactly dd_error's model
# ---------------------------------------------------------------------------------------------
def test_dd_prediction_is_the_factor_model_and_reference_free():
    rng = np.random.default_rng(4)
    ukf = _ukf(P=np.eye(18) * 1e-6)
    ep = _epoch(ukf.p + ukf.R @ LEVER_ARM_M + rng.normal(0, 0.3, 3), 0, rng)
    model = differenced_model(ep, T_E, LEVER_ARM_M, SYSTEMS, use_sd=True)
    # reference = highest elevation per constellation: G00 (80 deg) and C08 (65 deg)
    assert [(s, int(idx[ref])) for s, idx, ref in model.groups] == [("G", 0), ("C", 8)]
    pose = ukf.pose
    expect, covs = [], []
    for s, ref in (("G", 0), ("C", 3)):
        m = ep.system == s
        expect.append(dd_error(pose, ep.sd_m[m], ep.sat_pos_ecef_m[m], ep.sat_clk_s[m], LEVER_ARM_M, T_E, ref))
        covs.append(dd_covariance(ep.sd_sigma_m[m] ** 2, np.zeros(m.sum()), ref))
    np.testing.assert_allclose(model.h(ukf.x), np.concatenate(expect), atol=1e-9)
    np.testing.assert_allclose(model.R, block_diag(*covs), atol=1e-12)
    # the unscented mean of the prediction is dd_error at the mean (tiny covariance)
    P0 = ukf.P.copy()
    info = ukf.update_double_differences(ep, FRAME, LEVER_ARM_M, SYSTEMS)
    assert info.accepted
    np.testing.assert_allclose(info.zhat, np.concatenate(expect), atol=1e-6)
    assert np.trace(ukf.P) < np.trace(P0)
    # the posterior does not depend on the reference satellites (DD information is invariant)
    a, b = _ukf(P=_random_cov(18, 5, 0.5)), _ukf(P=_random_cov(18, 5, 0.5))
    ep2 = dataclasses.replace(ep, el_rad=ep.el_rad.copy())
    ep2.el_rad[[2, 6]] = 1.5  # other references
    m2 = differenced_model(ep2, T_E, LEVER_ARM_M, SYSTEMS)
    assert [int(idx[ref]) for _, idx, ref in m2.groups] == [2, 6]
    a.update_double_differences(ep, FRAME, LEVER_ARM_M, SYSTEMS)
    b.update_double_differences(ep2, FRAME, LEVER_ARM_M, SYSTEMS)
    np.testing.assert_allclose(a.x.vec, b.x.vec, atol=1e-7)
    np.testing.assert_allclose(a.P, b.P, atol=1e-9)


def test_pseudorange_differences_eliminate_the_receiver_clock():
    """Without a base the between-satellite differences of pseudoranges are dd_error on pr_m:
    the receiver clocks (100 us, 30 km) cancel and the filter converges to the antenna."""
    rng = np.random.default_rng(6)
    ukf = _ukf()
    truth = ukf.p + ukf.R @ LEVER_ARM_M + np.array([3.0, -2.0, 1.0])
    for k in range(3):
        ep = dataclasses.replace(_epoch(truth, k, rng), sd_m=None, sd_sigma_m=None)
        info = ukf.update_pseudoranges(ep, FRAME, LEVER_ARM_M, SYSTEMS)
        assert info.accepted and info.dof == 7
    ant, cov = ukf.antenna_enu(LEVER_ARM_M)
    assert np.linalg.norm(ant - truth) < 4 * np.sqrt(np.trace(cov))
    assert np.sqrt(np.trace(cov)) < 1.0


def test_gnss_update_excludes_a_faulty_satellite():
    rng = np.random.default_rng(7)
    ukf = _ukf(P=np.diag(np.r_[np.full(3, 0.3), np.full(15, 0.05)]) ** 2)
    ep = _epoch(ukf.p + ukf.R @ LEVER_ARM_M, 0, rng, sd_sigma=0.3)
    ep.sd_m[3] += 60.0  # an NLOS reflection on G03
    info = ukf.update_double_differences(ep, FRAME, LEVER_ARM_M, SYSTEMS)
    assert info.accepted and info.n_excluded == 1 and info.dof == 6
    assert np.linalg.norm(ukf.p - np.array([10.0, -5.0, 0.5])) < 1.5


# ---------------------------------------------------------------------------------------------
# 2. Every informative update shrinks the covariance (trace and Loewner order)
# ---------------------------------------------------------------------------------------------
def _shrinks(P_before: np.ndarray, P_after: np.ndarray) -> None:
    assert np.trace(P_after) < np.trace(P_before)
    assert np.linalg.eigvalsh(P_before - P_after).min() > -1e-10


def test_updates_shrink_the_covariance():
    rng = np.random.default_rng(8)
    ukf = _ukf(P=_random_cov(18, 9, 0.05))
    ukf.clone_pose()
    assert ukf.layout.dim == 24 and ukf.has_clone
    T_prev = ukf.pose
    for _ in range(50):  # half a second of driving
        ukf.predict(0.01, np.array([0.0, 0.0, 0.2]), ukf.R.T @ (-GRAVITY_ENU_M_S2) + np.array([0.5, 0.0, 0.0]))
    T_rel = T_prev.between(ukf.pose)
    cov6 = np.diag([0.002, 0.002, 0.004, 0.02, 0.02, 0.03]) ** 2
    steps = [
        ("odometry", lambda: ukf.update_odometry(T_rel, cov6)),
        ("city_model", lambda: ukf.update_position_prior(ukf.p + rng.normal(0, 0.3, 3),
                                                         np.array([[0.2, 0.05, 0], [0.05, 0.5, 0], [0, 0, 0.3]]))),
        ("imu_orientation", lambda: ukf.update_orientation(ukf.R @ so3_exp(rng.normal(0, 0.01, 3)),
                                                           np.diag([0.02, 0.02, 0.05]) ** 2)),
        ("dd", lambda: ukf.update_double_differences(
            _epoch(ukf.p + ukf.R @ LEVER_ARM_M + rng.normal(0, 0.2, 3), 0, rng), FRAME, LEVER_ARM_M, SYSTEMS)),
    ]
    for name, step in steps:
        P0 = ukf.P.copy()
        info = step()
        assert info.accepted, name
        _shrinks(P0, ukf.P)
        if name == "odometry":
            # the relative pose is now known about as well as the odometry says (it is nonlinear)
            wm, wc, _ = ukf.weights()
            _, X = ukf.sigma_points()
            Z = np.array([between_error(clone_pose_of(X[i]), pose_of(X[i]), T_rel) for i in range(len(X))])
            dZ = Z - wm @ Z
            rel_cov = dZ.T @ (wc[:, None] * dZ)
            assert (np.sqrt(np.diag(rel_cov)) < 1.1 * np.sqrt(np.diag(cov6))).all()
    # marginalising the clone keeps the navigation block unchanged
    P_nav = ukf.P[:18, :18].copy()
    ukf.drop_clone()
    np.testing.assert_array_equal(ukf.P, P_nav)


def test_fixed_previous_pose_odometry_is_overconfident():
    """The paper's S(26)-(27) with the previous estimate held fixed claims more than the
    cloned form: it ignores the previous pose's uncertainty."""
    a = _ukf(P=_random_cov(18, 10, 0.5))
    b = _ukf(P=_random_cov(18, 10, 0.5))
    prev = a.pose
    b.clone_pose()
    for f in (a, b):
        f.predict_constant_velocity(1.0)
    T_rel = prev.between(a.pose)
    cov6 = np.diag([0.002] * 3 + [0.02] * 3) ** 2
    a.update_odometry(T_rel, cov6, pose_prev=prev)
    b.update_odometry(T_rel, cov6)
    assert np.trace(a.block_cov("p")) < 0.05 * np.trace(b.block_cov("p"))


# ---------------------------------------------------------------------------------------------
# 4. A constructed run: static start, then driving; NEES and errors against truth
# ---------------------------------------------------------------------------------------------
IMU_HZ = 100
T0_S = 1.4e9


@dataclasses.dataclass
class _Run:
    t_ep: np.ndarray
    pose: list[gtsam.Pose3]
    ant_enu: np.ndarray
    epochs: list[GnssEpoch]
    imu: ImuSeries
    odo: dict[int, RelativePose]
    priors: dict[int, PriorMatch]


def _simulate(seed: int, duration_s: float = 16.0, static_s: float = 2.0,
              settings: UkfSettings | None = None, orientation: bool = True) -> _Run:
    """Truth integrated with the filter's own discrete kinematics from the true IMU signals;
    the IMU then gets turn-on biases, bias random walk and white noise at the settings' values."""
    s = settings or UkfSettings()
    rng = np.random.default_rng(seed)
    dt = 1.0 / IMU_HZ
    n = int(round(duration_s * IMU_HZ)) + 1
    t = np.arange(n) * dt
    w_ie = earth_rate_enu(FRAME)
    R = gtsam.Rot3.Ypr(rng.uniform(-np.pi, np.pi), 0.01, -0.02).matrix()
    p, v = np.array([5.0, -3.0, 0.5]), np.zeros(3)
    P_, R_, gyro, acc = [], [], np.zeros((n, 3)), np.zeros((n, 3))
    for i in range(n):
        P_.append(p.copy())
        R_.append(R.copy())
        tm = t[i] - static_s
        if tm < 0:
            w_b, a_b = np.zeros(3), np.zeros(3)
        else:
            speed = np.linalg.norm(v)
            a_fwd = 1.0 if tm < 5.0 else 0.3 * np.sin(0.5 * tm)
            w_b = np.array([0.02 * np.sin(1.3 * tm), 0.02 * np.cos(0.9 * tm), 0.25 * np.sin(0.35 * tm)])
            a_b = np.array([a_fwd, speed * w_b[2], 0.0])
        f_b = a_b - R.T @ GRAVITY_ENU_M_S2
        gyro[i], acc[i] = w_b + R.T @ w_ie, f_b
        a_enu = R @ f_b + GRAVITY_ENU_M_S2
        p = p + v * dt + 0.5 * a_enu * dt * dt
        v = v + a_enu * dt
        R = R @ so3_exp(w_b * dt)
    b_w = 0.001 * rng.standard_normal(3) + np.cumsum(
        s.gyro_bias_rw_rad_s2_sqrt_hz * np.sqrt(dt) * rng.standard_normal((n, 3)), axis=0)
    b_a = 0.03 * rng.standard_normal(3) + np.cumsum(
        s.accel_bias_rw_m_s3_sqrt_hz * np.sqrt(dt) * rng.standard_normal((n, 3)), axis=0)
    gyro_m = gyro + b_w + s.gyro_noise_rad_s_sqrt_hz / np.sqrt(dt) * rng.standard_normal((n, 3))
    acc_m = acc + b_a + s.accel_noise_m_s2_sqrt_hz / np.sqrt(dt) * rng.standard_normal((n, 3))
    sig_q = np.asarray(s.orientation_sigma_rad)
    quat = np.full((n, 4), np.nan)
    if orientation:
        Rq = np.array([R_[i] @ so3_exp(sig_q * rng.standard_normal(3)) for i in range(n)])
        from scipy.spatial.transform import Rotation

        quat = Rotation.from_matrix(Rq).as_quat()
    imu = ImuSeries(np.array([gps_to_unix_ns(T0_S + x) for x in t], np.int64), quat, gyro_m, acc_m)
    # GNSS epochs at 1 Hz, odometry between them, city-model priors at about half of them
    idx = np.arange(0, n, IMU_HZ)
    poses = [gtsam.Pose3(gtsam.Rot3(R_[i]), gtsam.Point3(*P_[i])) for i in idx]
    ant = np.array([P_[i] + R_[i] @ LEVER_ARM_M for i in idx])
    epochs = [_epoch(ant[k], k, rng, sd_sigma=0.5, t_s=T0_S + t[i]) for k, i in enumerate(idx)]
    sig6 = np.array([0.003, 0.003, 0.005, 0.03, 0.03, 0.04])
    odo = {}
    for k in range(1, len(idx)):
        xi = sig6 * rng.standard_normal(6)
        odo[k] = RelativePose(k - 1, k, poses[k - 1].between(poses[k]).compose(gtsam.Pose3.Expmap(xi)),
                              np.diag(sig6**2))
    priors = {}
    for k in range(len(idx)):
        if rng.uniform() < 0.5:
            c = np.array([[0.3, 0.1, 0.0], [0.1, 0.8, 0.0], [0.0, 0.0, 0.4]])
            priors[k] = PriorMatch(k, True, "", P_[idx[k]] + rng.multivariate_normal(np.zeros(3), c), c,
                                   np.eye(3), np.zeros(3), 1.0, 0.1, 0.0, 100)
    return _Run(T0_S + t[idx], poses, ant, epochs, imu, odo, priors)


class _FakeLidar:
    """The navigator's LiDAR interface on the constructed run: its odometry and one scan per epoch."""

    def __init__(self, run: _Run) -> None:
        self.run = run
        self.k_of = {round(float(t), 6): k for k, t in enumerate(run.t_ep)}

    def on_frame(self, ev) -> None:  # no frames in this stream
        pass

    def relative(self, k_prev: int, t_prev_s: float, k: int, t_s: float) -> RelativePose | None:
        r = self.run.odo.get(self.k_of[round(float(t_s), 6)])
        return None if r is None or r.k_prev != self.k_of[round(float(t_prev_s), 6)] else r

    def at_epoch(self, t_s: float) -> LidarEpoch:
        return LidarEpoch(self.k_of[round(float(t_s), 6)], t_s, t_s)

    def epoch_to_frame(self, t_epoch_s: float, t_frame_s: float) -> np.ndarray:
        return np.eye(4)


class _FakeMatcher:
    def __init__(self, run: _Run) -> None:
        self.run = run
        self.calls: list[tuple[int, float]] = []

    def match(self, k, le, d_ep_fr, T_enu_body_guess, search_m: float = 0.0, free_enu=None) -> PriorMatch | None:
        self.calls.append((le.frame_index, search_m))
        return self.run.priors.get(le.frame_index)


def run_ukf(run: _Run, imu: ImuSeries | None, s: UkfSettings):
    """The UKF navigator over the constructed run's events (GNSS epochs, IMU samples)."""
    front = NavigatorSettings(lidar_nlos=False, city_model_priors=True)
    u = UkfNavigator(s, front, Platform(FRAME, LEVER_ARM_M, tuple(SYSTEMS), np.eye(4)), None, _FakeLidar(run),
                     matcher=_FakeMatcher(run))
    stream = ImuStream.from_series(imu) if imu is not None else None
    u.run(replay([GnssEvent(e.t_s, e) for e in run.epochs], None, stream))
    return u, u.trajectory()


def _errors(run: _Run, est) -> tuple[np.ndarray, np.ndarray]:
    err = FRAME.to_enu(est.pos_ecef_m) - run.ant_enu
    return err, est.cov_enu_m2


def _consistency(M: int, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-epoch ensemble-average position NEES (after the static window) and all errors of M
    independent constructed runs, with the checks every run must pass."""
    s = UkfSettings()
    per_epoch, errs = [], []
    for seed in range(M):
        run = _simulate(seed, duration_s=duration_s, settings=s)
        u, est = run_ukf(run, run.imu, s)
        err, cov = _errors(run, est)
        assert not est.available[:2].any() and est.available[2:].all()  # the static window
        assert est.info["init"]["heading"] == "imu_orientation" and est.info["init"]["static"]
        assert est.info["odometry"] == len(run.t_ep) - 3 and est.info["rejected"] == 0
        assert np.isfinite(est.latency_s).all() and est.latency_s.shape == (len(run.t_ep),)
        # NLOS decisions are made at the filter's estimate once it exists, not before
        assert u.records[0].decisions is None and all(r.decisions is not None for r in u.records[2:])
        ok = est.available
        per_epoch.append(nees(err[ok], cov[ok]))
        errs.append(err[ok])
    return np.mean(per_epoch, axis=0), np.array(errs)


def _check_consistency(M: int, anees: np.ndarray, errs: np.ndarray, inside: float) -> None:
    """The ensemble-average NEES, averaged over the epochs after the first three, lies in the
    chi-square 95 % band of an M-run average (the band of a time-and-ensemble average of
    correlated values is narrower than that, so this band is the conservative choice), and so
    do most single epochs; errors are bounded once the GNSS has converged."""
    lo, hi = nees_band(M, 3)
    late = anees[3:]
    assert lo < late.mean() < hi, (late.mean(), lo, hi)
    assert np.mean((late > lo) & (late < hi)) >= inside, (late, lo, hi)
    e = errs[:, 3:]
    assert np.sqrt(np.mean(np.sum(e[..., :2] ** 2, axis=-1))) < 0.5
    assert np.abs(e).max() < 1.0


def test_constructed_run_is_consistent_and_accurate():
    """Six independent runs: a static start, then ten seconds of driving with turns."""
    anees, errs = _consistency(6, 12.0)
    _check_consistency(6, anees, errs, inside=0.8)


def test_smoothed_runs_are_more_accurate_and_still_consistent():
    """The unscented RTS smoother over the same six runs: every run's error shrinks (measured:
    to 0.31-0.76 of the filter's RMS), every available epoch stays available, and the smoothed
    covariance is still consistent with its errors (ensemble NEES in the chi-square band;
    measured 1.58, the filter's 2.20)."""
    s = UkfSettings()
    per_epoch = []
    for seed in range(6):
        run = _simulate(seed, duration_s=12.0, settings=s)
        u, est = run_ukf(run, run.imu, s)
        sm = u.trajectory(smoothed=True)
        assert sm.source == "ukf_smoothed" and (sm.available == est.available).all()
        ok = est.available
        ef, _ = _errors(run, est)
        es, cs = _errors(run, sm)
        rms = [np.sqrt(np.mean(np.sum(e[ok][3:, :2] ** 2, axis=1))) for e in (ef, es)]
        assert rms[1] < 0.8 * rms[0], rms
        assert np.abs(es[ok][3:]).max() < 1.0
        per_epoch.append(nees(es[ok], cs[ok]))
    lo, hi = nees_band(6, 3)
    assert lo < np.mean(per_epoch, axis=0)[3:].mean() < hi


def test_a_navigator_that_keeps_nothing_has_the_same_filter_and_no_smoother():
    """``keep_records`` off (a long live stream): the filter's estimates are the same, nothing
    accumulates, and asking for the smoothing is a clear error."""
    from pgnss_graph.errors import PgnssError

    s = UkfSettings()
    run = _simulate(1, duration_s=8.0, settings=s)
    u, est = run_ukf(run, run.imu, s)
    front = NavigatorSettings(lidar_nlos=False, city_model_priors=True)
    lean = UkfNavigator(s, front, Platform(FRAME, LEVER_ARM_M, tuple(SYSTEMS), np.eye(4)), None, _FakeLidar(run),
                        matcher=_FakeMatcher(run))
    lean.keep_records = False
    lean.run(replay([GnssEvent(e.t_s, e) for e in run.epochs], None, ImuStream.from_series(run.imu)))
    assert not lean.records and not lean.smoother_steps and u.smoother_steps
    np.testing.assert_array_equal(lean.trajectory().pos_ecef_m, est.pos_ecef_m)
    with pytest.raises(PgnssError, match="keep_records is off"):
        lean.trajectory(smoothed=True)


@pytest.mark.slow
def test_constructed_runs_are_consistent_long():
    """Thirty runs of half a minute (measured: time-average 2.87, every epoch in [2.19, 3.94])."""
    anees, errs = _consistency(30, 30.0)
    _check_consistency(30, anees, errs, inside=0.9)


def test_run_without_imu_orientation_takes_heading_from_motion_and_without_imu_runs_cv():
    s = UkfSettings(static_init_s=1.0)
    run = _simulate(3, duration_s=12.0, settings=s, orientation=False)
    # Doppler for the heading: the epochs' rates from the true antenna velocity
    for k, ep in enumerate(run.epochs):
        if 0 < k < len(run.epochs) - 1:
            v_enu = (run.ant_enu[k + 1] - run.ant_enu[k - 1]) / 2.0
            los = ep.sat_pos_ecef_m - FRAME.to_ecef(run.ant_enu[k])
            los /= np.linalg.norm(los, axis=1, keepdims=True)
            ep.rate_m_s = -los @ (FRAME.R_enu_ecef.T @ v_enu)
    _, est = run_ukf(run, run.imu, s)
    assert est.info["init"]["heading"] == "doppler"
    first = int(np.argmax(est.available))
    assert 2 <= first <= 6 and est.available[first:].all()
    err, _ = _errors(run, est)
    assert np.abs(err[first + 3:]).max() < 1.5
    # no IMU at all: constant velocity between epochs, odometry and GNSS carry the filter
    _, est = run_ukf(run, None, s)
    first = int(np.argmax(est.available))
    err, cov = _errors(run, est)
    assert np.abs(err[first + 3:]).max() < 1.5
    assert np.isfinite(est.clocks_s["G"][first:]).all()
    assert est.clocks_s["G"][first:] == pytest.approx(1e-4, abs=1e-8)


def test_imu_gap_is_bridged_by_constant_velocity():
    """The IMU stops after 7 s: later epochs are predicted without it (holding the last sample
    for seconds would integrate a stale acceleration) and odometry + GNSS keep the estimate."""
    s = UkfSettings()
    run = _simulate(4, duration_s=12.0, settings=s)
    keep = np.arange(len(run.imu.stamp_ns)) < 7 * IMU_HZ
    imu = ImuSeries(run.imu.stamp_ns[keep], run.imu.quat_xyzw[keep], run.imu.gyro_rad_s[keep],
                    run.imu.acc_m_s2[keep])
    _, est = run_ukf(run, imu, s)
    assert est.available[2:].all() and est.info["rejected"] == 0
    err, cov = _errors(run, est)
    assert np.abs(err[3:]).max() < 1.0
    assert nees(err[8:], cov[8:]).mean() < 3 * 3.0


def test_static_start_covers_the_scatter_of_the_averaged_fixes():
    """A static start whose fixes scatter by tens of metres (a deep canyon) must not start with
    the default 20 m: the initial sigma per axis is at least 3x the scatter of the fixes averaged."""
    from pgnss_graph.estimators.ukf.filter import initial_filter

    rng = np.random.default_rng(0)
    s = UkfSettings()
    ep = _epoch(np.zeros(3), 3, rng)
    ep = dataclasses.replace(ep, rate_m_s=np.full(ep.n, np.nan))
    t = np.linspace(0.0, 3.0, 301)  # a static IMU with its AHRS orientation (the heading source)
    imu = ImuStream(t, np.tile(-GRAVITY_ENU_M_S2, (t.size, 1)), np.zeros((t.size, 3)),
                    np.tile(np.eye(3), (t.size, 1, 1)))
    tight = [(float(k), rng.normal(0, 1.0, 3)) for k in range(4)]
    wide = [(0.0, np.array([0.0, 0.0, 150.0])), (1.0, np.array([4.0, 0.0, 340.0])),
            (2.0, np.array([0.0, 3.0, 345.0])), (3.0, np.array([2.0, 1.0, 338.0]))]
    sig = {}
    for name, buf in (("tight", tight), ("wide", wide)):
        out = initial_filter(s, buf, ep, 3, imu, None, FRAME, LEVER_ARM_M, np.zeros(3))
        assert out is not None and out[1]["static"]
        sig[name] = np.sqrt(np.diag(out[0].block_cov("p")))
    assert np.allclose(sig["tight"], s.init_pos_sigma_m)  # the default where the fixes agree
    spread = np.std(np.array([b[1] for b in wide]), axis=0)
    assert np.allclose(sig["wide"], np.maximum(s.init_pos_sigma_m, 3.0 * spread))
    assert sig["wide"][2] > 200.0


# ---------------------------------------------------------------------------------------------
# 6. Start-up from consistent fixes, a start while driving, odometry the IMU contradicts
# ---------------------------------------------------------------------------------------------
def _with_doppler(run: _Run) -> _Run:
    """The epochs' pseudorange rates from the true antenna velocity (a heading and a speed)."""
    for k, ep in enumerate(run.epochs):
        if 0 < k < len(run.epochs) - 1:
            v_enu = (run.ant_enu[k + 1] - run.ant_enu[k - 1]) / 2.0
            los = ep.sat_pos_ecef_m - FRAME.to_ecef(run.ant_enu[k])
            los /= np.linalg.norm(los, axis=1, keepdims=True)
            ep.rate_m_s = -los @ (FRAME.R_enu_ecef.T @ v_enu)
    return run


def test_snapshot_consistency_flags_an_nlos_fix_and_needs_redundancy():
    from pgnss_graph.gnss.consistency import snapshot_consistency

    rng = np.random.default_rng(11)
    ep = _epoch(np.array([3.0, 4.0, 1.0]), 0, rng)
    ok, q, dof = snapshot_consistency(ep, 0.99)
    assert ok and dof == 9 - 3 - 2 and q < 15.0  # nine satellites, two clocks
    bad = dataclasses.replace(ep, pr_m=ep.pr_m.copy())
    bad.pr_m[4] += 60.0  # one reflected signal
    ok, q, _ = snapshot_consistency(bad, 0.99)
    assert not ok and q > 100.0
    # five satellites leave no redundancy to test with (G: 3, C: 2 -> 5 - 5 = 0)
    few = dataclasses.replace(ep, pr_m=np.where(np.arange(ep.n) < 3, ep.pr_m, np.nan))
    few.pr_m[5:7] = ep.pr_m[5:7]
    ok, _, dof = snapshot_consistency(few, 0.99)
    assert not ok and dof == 0
    # the test re-solves the epoch: a snapshot position off by metres is not held against it
    moved = dataclasses.replace(ep, spp_ecef_m=ep.spp_ecef_m + 8.0)
    assert snapshot_consistency(moved, 0.99)[0]


def test_start_waits_for_consistent_fixes_and_takes_the_doppler_when_moving():
    """The first six fixes carry a 150 m reflection and sit 300 m too high (the 16-beam canyon's
    start): the filter starts at the first fix that agrees with its own pseudoranges, by then
    driving (no static window to average), with the Doppler's velocity (an accelerometer cannot
    tell a steady speed from standing still); started from the first fixes it is hundreds of
    metres off."""
    s = UkfSettings()
    run = _with_doppler(_simulate(5, duration_s=14.0, settings=s))
    n_bad = 6
    for k in range(n_bad):
        ep = run.epochs[k]
        ep.pr_m[2] += 150.0
        ep.spp_ecef_m = FRAME.to_ecef(run.ant_enu[k] + np.array([40.0, 25.0, 300.0]))
    u, est = run_ukf(run, run.imu, s)
    first = int(np.argmax(est.available))
    assert first == n_bad and est.available[first:].all()
    assert u.init_info["inconsistent_fixes"] == n_bad and not u.init_info["static"]
    v_true = (run.ant_enu[first + 1] - run.ant_enu[first - 1]) / 2.0
    assert np.linalg.norm(est.vel_enu_m_s[first] - v_true) < 0.5 and np.linalg.norm(v_true) > 3.0
    err, _ = _errors(run, est)
    assert np.abs(err[first:]).max() < 10.0 and np.abs(err[-3:]).max() < 2.0
    _, est0 = run_ukf(run, run.imu, s.model_copy(update={"init_consistency_probability": None}))
    err0, _ = _errors(run, est0)
    assert est0.available[2] and np.abs(err0[2]).max() > 100.0


def test_odometry_that_turns_the_wrong_way_is_rejected_against_the_imu():
    """One interval's registration turned 30 deg the wrong way (KISS-ICP on an open square): the
    IMU-driven prediction contradicts it, the update is refused and the attitude stays right."""
    from pgnss_graph.navigation.odometry_gate import REJECTED

    s = UkfSettings()
    run = _simulate(6, duration_s=12.0, settings=s)
    _, clean = run_ukf(run, run.imu, s)
    k_bad = 8
    o = run.odo[k_bad]
    run.odo[k_bad] = dataclasses.replace(
        o, T_prev_curr=o.T_prev_curr.compose(gtsam.Pose3(gtsam.Rot3.Yaw(np.radians(30.0)), np.zeros(3))))
    u, est = run_ukf(run, run.imu, s)
    v = {r.k: r.odometry_verdict for r in u.records if r.odometry_verdict is not None}
    assert v[k_bad].status == REJECTED and "filter's prediction" in v[k_bad].reason
    assert sum(x.status == REJECTED for x in v.values()) == 1 and u.counts["odometry_rejected"] == 1

    def yaw_err(tr):
        return np.degrees([abs(gtsam.Rot3.Logmap(run.pose[k].rotation().between(
            gtsam.Rot3.Quaternion(q[3], q[0], q[1], q[2])))[2]) for k, q in enumerate(tr.quat_xyzw) if k >= k_bad])

    assert yaw_err(est).max() < yaw_err(clean).max() + 0.5  # as without the bad interval
    err, _ = _errors(run, est)
    assert np.abs(err[k_bad:]).max() < 1.0
    # a non-finite interval is never applied either
    run.odo[k_bad] = dataclasses.replace(o, T_prev_curr=gtsam.Pose3(gtsam.Rot3(), np.full(3, np.nan)))
    u, est = run_ukf(run, run.imu, s)
    assert u.counts["resets"] == 0 and est.available[2:].all()
