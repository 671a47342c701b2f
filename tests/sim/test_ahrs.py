"""The simulator's AHRS (``sim/ahrs.py``, ``sim/imu.simulate_imu``) against independent
computations: exact attitude without errors, gyro-only drift against the integrated bias, the
magnetometer's disturbance near walls, the old sinusoid for ``near_truth``, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.citymodel.mesh import Walls
from pgnss_graph.gnss.constants import OMEGA_E_GPS_RAD_S
from pgnss_graph.sim.ahrs import complementary_ahrs, distance_to_walls_m, magnetometer_heading_error, wrap_pi
from pgnss_graph.sim.imu import GRADES, GRAVITY_M_S2, euler_to_quat_xyzw, simulate_imu
from pgnss_graph.sim.scenario import AhrsHeading, Imu, ImuGrade, Vehicle
from pgnss_graph.sim.trajectory import Trajectory, euler_zyx_to_R

DT_S = 0.01
LAT_RAD = np.deg2rad(22.3)


def _turn_on_the_spot(duration_s: float = 60.0):
    """A vehicle turning on the spot (no linear acceleration: the accelerometer sees gravity
    only) with a yaw rate that rises and falls, rocking in roll and pitch. Body rates from the
    ZYX Euler rates: w = (r' - y' sin p, p' cos r + y' sin r cos p, -p' sin r + y' cos r cos p)."""
    t = np.arange(0.0, duration_s, DT_S)
    yaw_rate = 0.4 * (1.0 - np.cos(2 * np.pi * t / 20.0))  # rad/s, up to 46 deg/s
    yaw = 0.3 + 0.4 * (t - 20.0 / (2 * np.pi) * np.sin(2 * np.pi * t / 20.0))
    roll = np.deg2rad(2.0) * np.sin(2 * np.pi * t / 7.0)
    pitch = np.deg2rad(1.5) * np.sin(2 * np.pi * t / 11.0 + 1.0)
    roll_rate = np.deg2rad(2.0) * 2 * np.pi / 7.0 * np.cos(2 * np.pi * t / 7.0)
    pitch_rate = np.deg2rad(1.5) * 2 * np.pi / 11.0 * np.cos(2 * np.pi * t / 11.0 + 1.0)
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    gyro = np.column_stack([roll_rate - yaw_rate * sp, pitch_rate * cr + yaw_rate * sr * cp,
                            -pitch_rate * sr + yaw_rate * cr * cp])
    R = euler_zyx_to_R(roll, pitch, yaw)
    acc = np.einsum("nji,j->ni", R, np.array([0.0, 0.0, GRAVITY_M_S2]))
    return t, roll, pitch, yaw, gyro, acc


def test_without_errors_the_filter_returns_the_true_attitude_through_a_turn():
    t, roll, pitch, yaw, gyro, acc = _turn_on_the_spot()
    assert np.ptp(yaw) > 2 * np.pi  # more than a full turn
    for mag in (yaw, None):  # with a perfect magnetometer, and gyro-only
        r, p, y = complementary_ahrs(DT_S, gyro, acc, mag, float(yaw[0]), 10.0, 10.0)
        # first-order integration at 100 Hz through a 46 deg/s turn: hundredths of a degree
        assert np.abs(np.rad2deg(r - roll)).max() < 0.05
        assert np.abs(np.rad2deg(p - pitch)).max() < 0.05
        assert np.abs(np.rad2deg(wrap_pi(y - yaw))).max() < 0.05


def test_roll_and_pitch_err_under_acceleration_toward_the_accelerometer_tilt():
    # a level vehicle accelerating forward at 1.5 m/s^2 for 10 s: the accelerometer's tilt is
    # atan(1.5 / g) = 8.7 deg nose up; the filter follows it with its time constant
    n = int(20.0 / DT_S)
    acc = np.tile([0.0, 0.0, GRAVITY_M_S2], (n, 1))
    acc[200:1200, 0] = 1.5
    r, p, _ = complementary_ahrs(DT_S, np.zeros((n, 3)), acc, None, 0.0, 10.0, 10.0)
    tilt = np.arctan2(-1.5, GRAVITY_M_S2)
    expect = tilt * (1.0 - np.exp(-10.0 / 10.0))
    assert p[1199] == pytest.approx(expect, rel=0.01)
    assert np.abs(r).max() < 1e-12


def test_gyro_only_heading_drifts_like_the_integrated_bias():
    # standing level, a gyro with a constant bias and white noise: yaw(t) - yaw(0) = b_z t (a
    # bias about x or y would also tilt the filter, by b tau, and leak b_y sin(roll) into yaw)
    n = int(300.0 / DT_S)
    t = np.arange(n) * DT_S
    rng = np.random.default_rng(1)
    bias = np.deg2rad([0.0, 0.0, 0.03])  # rad/s
    gyro = bias + 1e-3 * rng.standard_normal((n, 3))
    acc = np.tile([0.0, 0.0, GRAVITY_M_S2], (n, 1)) + 0.01 * rng.standard_normal((n, 3))
    _, _, y = complementary_ahrs(DT_S, gyro, acc, None, 0.5, 10.0, 10.0)
    drift = y - 0.5
    assert np.rad2deg(drift[-1]) == pytest.approx(np.rad2deg(bias[2]) * t[-1], rel=0.02)  # 9 deg
    # what is left is the noise's random walk: 1e-3 rad/s * 0.01 s * sqrt(30000) = 0.1 deg
    assert np.abs(np.rad2deg(drift - bias[2] * t)).max() < 0.3


def _loop(duration_s: float = 60.0, seed: int = 2) -> Trajectory:
    corners = np.array([[0.0, 0.0], [120.0, 0.0], [120.0, 80.0], [0.0, 80.0]])
    return Trajectory(corners, Vehicle(duration_s=duration_s, start_wait_s=3.0), np.random.default_rng(seed))


def test_gyro_only_drift_in_the_simulator_follows_its_own_gyro_bias():
    traj = _loop()
    cfg = Imu(ahrs={"heading": "gyro_only"})  # automotive: its bias 0.05 deg/s (1 sigma)
    drifts = []
    for seed in range(5):
        imu = simulate_imu(cfg, traj, traj.duration_s, LAT_RAD, np.random.default_rng(seed))
        m = traj.sample(imu.t_s)
        err = wrap_pi(np.arctan2(*_yaw_sin_cos(imu.quat_xyzw)) - m.yaw_rad)
        # the AHRS does not know the Earth rate: its vertical part adds to the bias
        rate_rad_s = imu.gyro_bias_rad_s[:, 2] + OMEGA_E_GPS_RAD_S * np.sin(LAT_RAD)
        expect = np.concatenate([[0.0], np.cumsum(rate_rad_s[1:]) * DT_S])
        drifts.append(abs(np.rad2deg(expect[-1])))
        # what remains: the gyro's white noise and, in the corners, the filter's tilt errors
        # there (braking and the centripetal acceleration tilt it by a few degrees) projecting
        # the turn rate: psi' cos(r - r_est) cos(p) / cos(p_est), 0.2 deg per 90 deg corner
        dev_deg = np.abs(np.rad2deg(wrap_pi((err - err[0]) - expect)))
        assert dev_deg.max() < 0.5 + 0.05 * np.abs(np.rad2deg(expect)).max()
        assert dev_deg[-1] < 0.1 + 0.05 * abs(np.rad2deg(expect[-1]))
    assert max(drifts) > 2.0  # a drift there to be seen


def _yaw_sin_cos(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y, z, w = q.T
    return 2 * (w * z + x * y), 1 - 2 * (y * y + z * z)


def test_distance_to_walls_against_geometry():
    walls = _street_walls()
    xy = np.array([[0.0, 2.0], [0.0, -30.0], [600.0, 10.0], [-550.0, -3.0]])
    # walls y = 0 and y = -40 between x = -500 and 500; beyond the end the distance is to it
    assert distance_to_walls_m(xy, walls.p0, walls.p1) == pytest.approx(
        [2.0, 10.0, np.hypot(100.0, 10.0), np.hypot(50.0, 3.0)])
    assert np.isinf(distance_to_walls_m(xy, np.zeros((0, 2)), np.zeros((0, 2)))).all()


def _street_walls() -> Walls:
    p0 = np.array([[-500.0, 0.0], [500.0, -40.0]])
    p1 = np.array([[500.0, 0.0], [-500.0, -40.0]])
    n = len(p0)
    return Walls(p0, p1, np.zeros(n), np.full(n, 30.0), np.zeros((n, 3)), np.arange(n))


def test_the_magnetometer_is_disturbed_more_near_walls():
    # the same 2 km of a street driven 2 m from its wall and 60 m from it
    arc = np.arange(0.0, 2000.0, 0.1)
    near = magnetometer_heading_error(arc, np.full(arc.size, 2.0), 8.0, 10.0, 0.5, 20.0, np.random.default_rng(3))
    far = magnetometer_heading_error(arc, np.full(arc.size, 60.0), 8.0, 10.0, 0.5, 20.0, np.random.default_rng(3))
    amp_near, amp_far = 0.5 + 8.0 * np.exp(-0.2), 0.5 + 8.0 * np.exp(-6.0)
    assert np.rad2deg(near.std()) == pytest.approx(amp_near, rel=0.25)
    assert np.rad2deg(far.std()) == pytest.approx(amp_far, rel=0.25)
    # correlated along the drive: 1 m apart nearly the same, 100 m apart unrelated
    d = np.rad2deg(near)
    assert np.corrcoef(d[:-10], d[10:])[0, 1] > 0.9
    assert abs(np.corrcoef(d[:-1000], d[1000:])[0, 1]) < 0.3
    # through simulate_imu: a loop along a wall, its magnetometer error larger on the near side
    traj = _loop(120.0)
    walls = Walls(np.array([[-200.0, -3.0]]), np.array([[400.0, -3.0]]), np.zeros(1), np.ones(1),
                  np.zeros((1, 3)), np.zeros(1, int))
    errs = []
    for seed in range(6):
        imu = simulate_imu(Imu(ahrs={"heading": "gyro_mag", "mag_noise_deg": 0.0, "mag_offset_sigma_deg": 0.0}),
                           traj, traj.duration_s, LAT_RAD, np.random.default_rng(seed), walls)
        m = traj.sample(imu.t_s)
        errs.append(np.rad2deg(wrap_pi(np.arctan2(*_yaw_sin_cos(imu.quat_xyzw)) - m.yaw_rad)))
    err = np.concatenate(errs)
    y = np.tile(traj.sample(imu.t_s).pos_enu_m[:, 1], 6)
    moving = np.tile(traj.sample(imu.t_s).speed_m_s > 1.0, 6)
    assert np.abs(err[(y < 10.0) & moving]).mean() > 2.0 * np.abs(err[(y > 70.0) & moving]).mean()


def _old_simulate_imu_quat(cfg: Imu, traj: Trajectory, duration_s: float, rng: np.random.Generator):
    """The simulator's AHRS before the AHRS model (copied from it): the true attitude plus slow
    sinusoids, drawn after the samples."""
    acc_n, gyr_n, acc_b0, gyr_b0, acc_rw, gyr_rw, att_rp, att_y = GRADES[ImuGrade(cfg.grade)]
    n = int(np.floor(duration_s * cfg.rate_hz)) + 1
    t = np.arange(n) * (1.0 / cfg.rate_hz)
    m = traj.sample(t)
    rng.standard_normal(3)
    rng.standard_normal((n, 3))
    rng.standard_normal(3)
    rng.standard_normal((n, 3))
    rng.standard_normal((n, 3))
    rng.standard_normal((n, 3))
    err = np.column_stack([att_rp * np.sin(2 * np.pi * t / 97.0 + rng.uniform(0, 6.3)),
                           att_rp * np.sin(2 * np.pi * t / 131.0 + rng.uniform(0, 6.3)),
                           att_y * np.sin(2 * np.pi * t / 211.0 + rng.uniform(0, 6.3))])
    return euler_to_quat_xyzw(m.roll_rad + err[:, 0], m.pitch_rad + err[:, 1], m.yaw_rad + err[:, 2]), att_rp, att_y


def test_near_truth_is_the_old_formula_exactly():
    traj = _loop(20.0)
    cfg = Imu(ahrs={"heading": "near_truth"})
    imu = simulate_imu(cfg, traj, traj.duration_s, LAT_RAD, np.random.default_rng(9), _street_walls())
    q_old, att_rp, att_y = _old_simulate_imu_quat(cfg, traj, traj.duration_s, np.random.default_rng(9))
    assert np.array_equal(imu.quat_xyzw, q_old)
    assert imu.att_sigma_rad == (att_rp, att_rp, att_y)


def test_every_mode_publishes_the_same_samples_and_is_reproducible():
    traj = _loop(20.0)
    walls = _street_walls()
    ref = simulate_imu(Imu(ahrs={"heading": "near_truth"}), traj, traj.duration_s, LAT_RAD,
                       np.random.default_rng(5), walls)
    for mode in AhrsHeading:
        a, b = (simulate_imu(Imu(ahrs={"heading": mode}), traj, traj.duration_s, LAT_RAD,
                             np.random.default_rng(5), walls) for _ in range(2))
        assert np.array_equal(a.acc_m_s2, ref.acc_m_s2) and np.array_equal(a.gyro_rad_s, ref.gyro_rad_s)
        assert np.array_equal(a.quat_xyzw, b.quat_xyzw) and a.att_sigma_rad == b.att_sigma_rad
        assert np.isfinite(a.quat_xyzw).all()


def test_the_stated_sigma_is_the_error_level_and_none_says_no_heading():
    traj = _loop(60.0)
    for mode in (AhrsHeading.GYRO_MAG, AhrsHeading.GYRO_ONLY):
        imu = simulate_imu(Imu(ahrs={"heading": mode}), traj, traj.duration_s, LAT_RAD,
                           np.random.default_rng(6), _street_walls())
        m = traj.sample(imu.t_s)
        e_yaw = wrap_pi(np.arctan2(*_yaw_sin_cos(imu.quat_xyzw)) - m.yaw_rad)
        assert imu.att_sigma_rad[2] == pytest.approx(np.sqrt(np.mean(e_yaw ** 2)))
        assert all(s < np.deg2rad(20.0) for s in imu.att_sigma_rad)
    from pgnss_graph.sensors.imu import UNKNOWN_YAW_VAR_RAD2

    imu = simulate_imu(Imu(ahrs={"heading": "none"}), traj, traj.duration_s, LAT_RAD,
                       np.random.default_rng(6), _street_walls())
    assert imu.att_sigma_rad[2] ** 2 >= UNKNOWN_YAW_VAR_RAD2 and imu.att_sigma_rad[0] < np.deg2rad(5.0)
