"""IMU measurements from the ground-truth motion: specific force and angular rate in the IMU
frame, with turn-on biases, bias random walk and white noise of a chosen grade.

Specific force f = R_bn (a_n - g_n) with g_n = (0, 0, -9.80665) m/s^2 in ENU (a static IMU
reads +9.81 on its z axis); angular rate w = yaw rate about body z plus the Earth rotation
seen in the body frame. The AHRS orientation output is the true attitude with small errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..gnss.constants import OMEGA_E_GPS_RAD_S
from .scenario import Imu, ImuGrade
from .trajectory import Trajectory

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
                 rng: np.random.Generator) -> ImuSamples:
    """IMU at ``cfg.rate_hz`` over [0, duration]; IMU frame = body frame."""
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
    # AHRS orientation: the true attitude plus slowly varying errors.
    err = np.column_stack([att_rp * np.sin(2 * np.pi * t / 97.0 + rng.uniform(0, 6.3)),
                           att_rp * np.sin(2 * np.pi * t / 131.0 + rng.uniform(0, 6.3)),
                           att_y * np.sin(2 * np.pi * t / 211.0 + rng.uniform(0, 6.3))])
    quat = euler_to_quat_xyzw(m.roll_rad + err[:, 0], m.pitch_rad + err[:, 1], m.yaw_rad + err[:, 2])
    return ImuSamples(t, acc, gyr, quat, acc_sigma, gyr_sigma, (att_rp, att_rp, att_y), acc_bias,
                      gyr_bias)


def euler_to_quat_xyzw(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (rad) -> unit quaternions (n, 4) in x, y, z, w order."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.column_stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])
