"""IMU measurements from the ground-truth motion: specific force and angular rate in the IMU
frame, with turn-on biases, bias random walk and white noise of a chosen grade.

Specific force f = R_bn (a_n - g_n) with g_n = (0, 0, -9.80665) m/s^2 in ENU (a static IMU
reads +9.81 on its z axis); angular rate w = yaw rate about body z plus the Earth rotation
seen in the body frame. The AHRS orientation output is computed from these samples
(``scenario.Ahrs``, ``sim/ahrs.py``): a complementary filter with a magnetometer disturbed near
buildings (default), gyro-only heading, no heading at all, or (``near_truth``) the true
attitude with small slow errors, as the simulator had it before.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..gnss.constants import OMEGA_E_GPS_RAD_S
from .ahrs import (NO_HEADING_YAW_VAR_RAD2, complementary_ahrs, distance_to_walls_m,
                   magnetometer_heading_error, wrap_pi)
from .scenario import AhrsHeading, Imu, ImuGrade
from .trajectory import MotionSample, Trajectory

if TYPE_CHECKING:
    from ..citymodel.mesh import Walls

GRAVITY_M_S2 = 9.80665

# (accel noise m/s^2/sqrt(Hz), gyro noise rad/s/sqrt(Hz), accel bias sigma m/s^2, gyro bias sigma
#  rad/s, accel bias random walk m/s^3/sqrt(Hz), gyro bias random walk rad/s^2/sqrt(Hz),
#  attitude error sigma rad (roll/pitch), heading error sigma rad)
GRADES = {
    ImuGrade.CONSUMER: (4.0e-3, 3.0e-4, 0.08, np.deg2rad(0.3), 4.0e-4, 4.0e-5, np.deg2rad(1.0), np.deg2rad(5.0)),
    ImuGrade.AUTOMOTIVE: (1.0e-3, 1.0e-4, 0.02, np.deg2rad(0.05), 1.0e-4, 5.0e-6, np.deg2rad(0.3), np.deg2rad(1.5)),
    ImuGrade.TACTICAL: (2.5e-4, 5.0e-6, 0.003, np.deg2rad(0.0003), 1.0e-5, 1.0e-7, np.deg2rad(0.05), np.deg2rad(0.3)),
}


@dataclass
class ImuSamples:
    """t_s (n,) since start; acc_m_s2, gyro_rad_s (n, 3) in the IMU frame; quat_xyzw (n, 4)
    ENU<-IMU orientation (AHRS output); and the noise figures used (for message covariances)."""

    t_s: np.ndarray
    acc_m_s2: np.ndarray
    gyro_rad_s: np.ndarray
    quat_xyzw: np.ndarray
    acc_sigma_m_s2: float
    gyro_sigma_rad_s: float
    att_sigma_rad: tuple[float, float, float]
    acc_bias_m_s2: np.ndarray
    gyro_bias_rad_s: np.ndarray


def simulate_imu(cfg: Imu, traj: Trajectory, duration_s: float, lat_rad: float,
                 rng: np.random.Generator, walls: Walls | None = None) -> ImuSamples:
    """IMU at ``cfg.rate_hz`` over [0, duration]; IMU frame = body frame.

    Parameters
    ----------
    cfg : the scenario's IMU (grade, rate, ``ahrs`` model)
    traj : the true motion;  duration_s : seconds simulated;  lat_rad : latitude (Earth rate)
    rng : random generator (the samples' draws come first, so every AHRS mode publishes the
        same accelerometer and gyro samples for the same seed)
    walls : the true world's :class:`~pgnss_graph.citymodel.mesh.Walls` (the magnetometer's
        disturbance grows near them), or None (no buildings)
    """
    acc_n, gyr_n, acc_b0, gyr_b0, acc_rw, gyr_rw, att_rp, att_y = GRADES[ImuGrade(cfg.grade)]
    n = int(np.floor(duration_s * cfg.rate_hz)) + 1
    dt = 1.0 / cfg.rate_hz
    t = np.arange(n) * dt
    m = traj.sample(t)
    r = m.R_enu_body()
    f_enu = m.acc_enu_m_s2 + np.array([0.0, 0.0, GRAVITY_M_S2])
    f_b = np.einsum("nji,nj->ni", r, f_enu)
    w_ie_enu = OMEGA_E_GPS_RAD_S * np.array([0.0, np.cos(lat_rad), np.sin(lat_rad)])
    w_b = np.einsum("nji,j->ni", r, w_ie_enu) + m.omega_body_rad_s
    acc_bias = acc_b0 * rng.standard_normal(3) + np.cumsum(acc_rw * np.sqrt(dt) * rng.standard_normal((n, 3)), axis=0)
    gyr_bias = gyr_b0 * rng.standard_normal(3) + np.cumsum(gyr_rw * np.sqrt(dt) * rng.standard_normal((n, 3)), axis=0)
    acc_sigma = acc_n * np.sqrt(cfg.rate_hz)
    gyr_sigma = gyr_n * np.sqrt(cfg.rate_hz)
    acc = f_b + acc_bias + acc_sigma * rng.standard_normal((n, 3))
    gyr = w_b + gyr_bias + gyr_sigma * rng.standard_normal((n, 3))
    mode = AhrsHeading(cfg.ahrs.heading)
    if mode == AhrsHeading.NEAR_TRUTH:
        # the true attitude plus slowly varying errors (the simulator before the AHRS model)
        err = np.column_stack([att_rp * np.sin(2 * np.pi * t / 97.0 + rng.uniform(0, 6.3)),
                               att_rp * np.sin(2 * np.pi * t / 131.0 + rng.uniform(0, 6.3)),
                               att_y * np.sin(2 * np.pi * t / 211.0 + rng.uniform(0, 6.3))])
        quat = euler_to_quat_xyzw(m.roll_rad + err[:, 0], m.pitch_rad + err[:, 1], m.yaw_rad + err[:, 2])
        return ImuSamples(t, acc, gyr, quat, acc_sigma, gyr_sigma, (att_rp, att_rp, att_y), acc_bias,
                          gyr_bias)
    roll, pitch, yaw, yaw_known = ahrs_attitude(cfg, m, acc, gyr, dt, walls, rng)
    quat = euler_to_quat_xyzw(roll, pitch, yaw)
    # what the message states: the realised RMS error of this drive (the simulator knows it),
    # a huge yaw variance where the AHRS has no heading
    rms = [float(np.sqrt(np.mean(wrap_pi(e) ** 2))) for e in
           (roll - m.roll_rad, pitch - m.pitch_rad, yaw - m.yaw_rad)]
    yaw_sigma = rms[2] if yaw_known else float(np.sqrt(NO_HEADING_YAW_VAR_RAD2))
    return ImuSamples(t, acc, gyr, quat, acc_sigma, gyr_sigma, (rms[0], rms[1], yaw_sigma), acc_bias,
                      gyr_bias)


def ahrs_attitude(cfg: Imu, m: MotionSample, acc_m_s2: np.ndarray, gyro_rad_s: np.ndarray, dt_s: float,
                  walls: Walls | None, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """The AHRS's roll, pitch, yaw (n,) each (rad, ZYX, ENU <- body) from the published samples.

    Parameters
    ----------
    cfg : the IMU configuration (``cfg.ahrs.heading`` not ``near_truth``)
    m : :class:`~pgnss_graph.sim.trajectory.MotionSample` at the sample times (the truth the
        magnetometer measures, and where the vehicle is relative to the walls)
    acc_m_s2, gyro_rad_s : (n, 3) published samples, body frame;  dt_s : sample interval (s)
    walls : the true world's walls (None: no buildings);  rng : random generator

    Returns
    -------
    roll_rad, pitch_rad, yaw_rad : (n,);  yaw_known : False for ``none`` (its yaw is the gyro's
        integral from a random start: a heading relative to power-on, not to north)
    """
    a = cfg.ahrs
    mode = AhrsHeading(a.heading)
    mag = None
    if mode == AhrsHeading.GYRO_MAG:
        xy = m.pos_enu_m[:, :2]
        step = 10  # the wall distance changes over metres, not over one 100 Hz sample
        idx = np.arange(0, xy.shape[0], step)
        if walls is not None and len(walls):
            d_sub = distance_to_walls_m(xy[idx], walls.p0, walls.p1)
            dist_m = np.interp(np.arange(xy.shape[0]), idx, d_sub)
        else:
            dist_m = np.full(xy.shape[0], np.inf)
        arc_m = np.concatenate([[0.0], np.cumsum(0.5 * (m.speed_m_s[1:] + m.speed_m_s[:-1]) * dt_s)])
        offset_rad = np.deg2rad(a.mag_offset_sigma_deg) * rng.standard_normal()
        disturbance_rad = magnetometer_heading_error(arc_m, dist_m, a.mag_near_wall_deg, a.mag_decay_m,
                                                     a.mag_floor_deg, a.mag_correlation_m, rng)
        noise_rad = np.deg2rad(a.mag_noise_deg) * rng.standard_normal(xy.shape[0])
        mag = m.yaw_rad + offset_rad + disturbance_rad + noise_rad
        yaw0 = float(mag[0])
    elif mode == AhrsHeading.GYRO_ONLY:
        yaw0 = float(m.yaw_rad[0] + np.deg2rad(a.initial_heading_sigma_deg) * rng.standard_normal())
    else:  # none: the gyro's integral from whatever heading the unit woke up with
        yaw0 = float(rng.uniform(-np.pi, np.pi))
    roll, pitch, yaw = complementary_ahrs(dt_s, gyro_rad_s, acc_m_s2, mag, yaw0, a.tilt_time_constant_s,
                                          a.heading_time_constant_s)
    return roll, pitch, yaw, mode != AhrsHeading.NONE


def euler_to_quat_xyzw(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (rad) -> unit quaternions (n, 4) in x, y, z, w order."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.column_stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])
