"""The AHRS orientation a vehicle's IMU publishes, computed from its own simulated samples.

A real automotive AHRS has no access to the true attitude: it integrates its (biased, noisy)
gyro and pulls the result toward two references, the accelerometer's gravity direction for roll
and pitch and a magnetometer's north for heading. Both references are wrong in the way that
matters for a vehicle in a city: the accelerometer sees the vehicle's own acceleration
(longitudinal and centripetal) as a tilt, and the magnetometer is disturbed by the steel of the
buildings next to the street. :func:`complementary_ahrs` is that filter, a first-order
complementary filter on ZYX Euler angles run sample by sample over the published samples;
:func:`magnetometer_heading_error` is the magnetometer's error along the drive.

Frames: ENU world, body x forward, y left, z up; angles ZYX (yaw from east, counter-clockwise).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from ..sensors.imu import UNKNOWN_YAW_VAR_RAD2

#: the yaw variance (rad^2) the simulator publishes when the AHRS gives no heading: sensor_msgs/Imu
#: has no flag for a roll/pitch-only AHRS, so it says so with a huge variance (readers take
#: anything from UNKNOWN_YAW_VAR_RAD2 up as "no heading")
NO_HEADING_YAW_VAR_RAD2 = 1.0e4
assert NO_HEADING_YAW_VAR_RAD2 >= UNKNOWN_YAW_VAR_RAD2


def complementary_ahrs(dt_s: float, gyro_rad_s: np.ndarray, acc_m_s2: np.ndarray,
                       mag_yaw_rad: np.ndarray | None, yaw0_rad: float,
                       tilt_time_constant_s: float, heading_time_constant_s: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll, pitch and yaw of a complementary-filter AHRS over regularly spaced samples.

    Per sample: the Euler angles are propagated with the gyro (ZYX kinematics, the mean rate of
    the interval's two samples), then roll and
    pitch move a share ``dt / tilt_time_constant_s`` of the way to the accelerometer's tilt and
    yaw a share ``dt / heading_time_constant_s`` toward the magnetometer's heading. Roll and
    pitch start at the first sample's tilt (the drive starts standing still), yaw at ``yaw0_rad``.

    Parameters
    ----------
    dt_s : sample interval (s)
    gyro_rad_s : (n, 3) angular rate, body frame (rad/s), as published (bias and noise included)
    acc_m_s2 : (n, 3) specific force, body frame (m/s^2), as published
    mag_yaw_rad : (n,) magnetometer heading (rad, from east, counter-clockwise), or None for a
        gyro-only heading
    yaw0_rad : initial heading (rad)
    tilt_time_constant_s, heading_time_constant_s : how slowly the references pull (s); a
        longer one trusts the gyro longer (less reference error, more gyro drift)

    Returns
    -------
    roll_rad, pitch_rad, yaw_rad : (n,) each; yaw continuous (not wrapped)
    """
    n = int(gyro_rad_s.shape[0])
    roll, pitch, yaw = np.empty(n), np.empty(n), np.empty(n)
    if n == 0:
        return roll, pitch, yaw
    # the accelerometer's tilt, vectorised (the loop below stays scalar arithmetic only)
    fx, fy, fz = acc_m_s2[:, 0], acc_m_s2[:, 1], acc_m_s2[:, 2]
    roll_acc = np.arctan2(fy, fz).tolist()
    pitch_acc = np.arctan2(-fx, np.hypot(fy, fz)).tolist()
    # the rates are instantaneous samples: the interval's mean rate integrates a steady turn
    # to second order (a 46 deg/s turn keeps its heading to hundredths of a degree)
    w_mid = np.vstack([gyro_rad_s[:1], 0.5 * (gyro_rad_s[1:] + gyro_rad_s[:-1])])
    wx, wy, wz = (w_mid[:, i].tolist() for i in range(3))
    k_tilt = min(dt_s / tilt_time_constant_s, 1.0)
    use_mag = mag_yaw_rad is not None
    k_yaw = min(dt_s / heading_time_constant_s, 1.0) if use_mag else 0.0
    mag = mag_yaw_rad.tolist() if use_mag else None
    r, p, y = roll_acc[0], pitch_acc[0], float(yaw0_rad)
    sin, cos, tan = math.sin, math.cos, math.tan
    two_pi = 2.0 * math.pi
    out_r, out_p, out_y = [0.0] * n, [0.0] * n, [0.0] * n
    for k in range(n):
        if k > 0:
            sr, cr = sin(r), cos(r)
            a = wy[k] * sr + wz[k] * cr
            r, p, y = (r + dt_s * (wx[k] + a * tan(p)), p + dt_s * (wy[k] * cr - wz[k] * sr),
                       y + dt_s * a / cos(p))
            r += k_tilt * (roll_acc[k] - r)
            p += k_tilt * (pitch_acc[k] - p)
            if use_mag:
                d = mag[k] - y
                d -= two_pi * math.floor((d + math.pi) / two_pi)  # the short way round
                y += k_yaw * d
        out_r[k], out_p[k], out_y[k] = r, p, y
    roll[:], pitch[:], yaw[:] = out_r, out_p, out_y
    return roll, pitch, yaw


def distance_to_walls_m(xy_m: np.ndarray, p0_m: np.ndarray, p1_m: np.ndarray,
                        chunk: int = 2048) -> np.ndarray:
    """Horizontal distance (m) of each point to the nearest wall segment.

    Parameters
    ----------
    xy_m : (n, 2) ENU points;  p0_m, p1_m : (w, 2) wall base end points (ENU m)

    Returns
    -------
    (n,) distances (m); +inf without walls
    """
    xy_m = np.asarray(xy_m, float).reshape(-1, 2)
    out = np.full(xy_m.shape[0], np.inf)
    if len(p0_m) == 0:
        return out
    d = p1_m - p0_m
    len2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    for a in range(0, xy_m.shape[0], chunk):  # bounded memory: (chunk, w) at a time
        q = xy_m[a:a + chunk, None, :] - p0_m[None, :, :]
        u = np.clip(np.einsum("nwj,wj->nw", q, d) / len2, 0.0, 1.0)
        e = q - u[..., None] * d[None, :, :]
        out[a:a + chunk] = np.sqrt(np.einsum("nwj,nwj->nw", e, e).min(axis=1))
    return out


def magnetometer_heading_error(arc_m: np.ndarray, wall_dist_m: np.ndarray, near_deg: float,
                               decay_m: float, floor_deg: float, correlation_m: float,
                               rng: np.random.Generator, grid_m: float = 1.0) -> np.ndarray:
    """Heading error (rad) of a magnetometer disturbed by nearby steel, along the drive.

    The error is ``amplitude(d) * u(s)``: ``u`` a unit-variance Gauss-Markov process in the
    distance driven ``s`` (correlation length ``correlation_m``: the disturbance belongs to a
    place, so it stands still while the vehicle does), ``amplitude(d) = floor + near * exp(-d /
    decay)`` with ``d`` the distance to the nearest wall (steel frames and rebar close by bend
    the field most).

    Parameters
    ----------
    arc_m : (n,) distance driven (m), non-decreasing
    wall_dist_m : (n,) distance to the nearest building wall (m)
    near_deg, decay_m, floor_deg, correlation_m : the model's figures (deg, m)
    rng : random generator (one draw of ``u`` on a ``grid_m`` grid of the distance driven)

    Returns
    -------
    (n,) heading error (rad), without the constant offset
    """
    arc_m = np.asarray(arc_m, float)
    n_grid = int(np.ceil((arc_m[-1] if arc_m.size else 0.0) / grid_m)) + 2
    phi = math.exp(-grid_m / correlation_m)
    w = rng.standard_normal(n_grid) * math.sqrt(1.0 - phi * phi)
    w[0] = rng.standard_normal()  # start in the stationary distribution
    u = lfilter([1.0], [1.0, -phi], w)
    u_s = np.interp(arc_m, np.arange(n_grid) * grid_m, u)
    amp_rad = np.deg2rad(floor_deg + near_deg * np.exp(-np.asarray(wall_dist_m, float) / decay_m))
    return amp_rad * u_s


def wrap_pi(a_rad: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi) (rad)."""
    return (np.asarray(a_rad) + np.pi) % (2 * np.pi) - np.pi


__all__ = ["complementary_ahrs", "distance_to_walls_m", "magnetometer_heading_error", "wrap_pi",
           "UNKNOWN_YAW_VAR_RAD2", "NO_HEADING_YAW_VAR_RAD2"]
