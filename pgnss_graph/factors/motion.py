"""Motion and clock models between consecutive states.

Native (used by the graphs, C++ speed):

- ``free_motion_factor``: GTSAM's ``ImuFactor`` with zero gravity and zero measurements, i.e.
  p_j = p_i + v_i dt, v_j = v_i, R_j = R_i, with the accelerometer noise density acting as
  white-noise acceleration and the gyro noise density as attitude random walk: a native
  constant-velocity model for Pose3 + velocity states.
- ``clock_second_difference_factor``: the clock-drift random walk as a linear factor on three
  consecutive clock biases, ((c_k - c_j)/dt_jk - (c_j - c_i)/dt_ij) ~ N(0, s^2), inside a
  ``LinearContainerFactor`` (exact: clocks are a vector space).

Python CustomFactors (explicit models; for tests, benchmarks and the optional constraint):

- Constant velocity (white-noise acceleration of PSD q, m^2/s^3): with dt between states,
  e = [t_j - t_i - v_i dt ; v_j - v_i] ~ N(0, q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]])
  (the exact discretisation, a dense 6x6 covariance). CustomFactor: no native factor links a
  Pose3 translation with a separate velocity state.
- Attitude random walk: native ``BetweenFactorPose3`` with identity measurement, rotation sigma
  sqrt(q_rot dt) and an uninformative translation part.
- Non-holonomic constraint of a ground vehicle: the body does not slide sideways or jump,
  e = [(R^T v)_y, (R^T v)_z]. CustomFactor.
- Receiver clock: bias integrates the drift, e = c_j - c_i - d_i dt ~ N(0, q_b dt); the drift is
  a random walk (native ``BetweenFactorDouble``).
"""

from __future__ import annotations

import gtsam
import numpy as np

from .geometry import skew


def wna_covariance(dt_s: float, q_m2_s3: float) -> np.ndarray:
    i3 = np.eye(3)
    return q_m2_s3 * np.block([[dt_s**3 / 3 * i3, dt_s**2 / 2 * i3], [dt_s**2 / 2 * i3, dt_s * i3]])


def constant_velocity_error(pose_i: gtsam.Pose3, vel_i: np.ndarray, pose_j: gtsam.Pose3,
                            vel_j: np.ndarray, dt_s: float) -> np.ndarray:
    return np.concatenate([pose_j.translation() - pose_i.translation() - np.asarray(vel_i) * dt_s,
                           np.asarray(vel_j) - np.asarray(vel_i)])


def constant_velocity_factor(xi: int, vi: int, xj: int, vj: int, dt_s: float,
                             q_m2_s3: float) -> gtsam.CustomFactor:
    noise = gtsam.noiseModel.Gaussian.Covariance(wna_covariance(dt_s, q_m2_s3))
    z3 = np.zeros((3, 3))
    i3 = np.eye(3)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list[np.ndarray] | None) -> np.ndarray:
        k = this.keys()
        pi, pj = values.atPose3(k[0]), values.atPose3(k[2])
        v_i, v_j = values.atPoint3(k[1]), values.atPoint3(k[3])
        if H is not None:
            H[0] = np.block([[z3, -pi.rotation().matrix()], [z3, z3]])
            H[1] = np.vstack([-dt_s * i3, -i3])
            H[2] = np.block([[z3, pj.rotation().matrix()], [z3, z3]])
            H[3] = np.vstack([z3, i3])
        return np.concatenate([pj.translation() - pi.translation() - v_i * dt_s, v_j - v_i])

    return gtsam.CustomFactor(noise, [xi, vi, xj, vj], error)


def attitude_random_walk_factor(xi: int, xj: int, dt_s: float, q_rot_rad2_s: float,
                                translation_sigma_m: float = 1e4) -> gtsam.NonlinearFactor:
    sig = np.concatenate([np.full(3, np.sqrt(q_rot_rad2_s * max(dt_s, 1e-3))),
                          np.full(3, translation_sigma_m)])
    return gtsam.BetweenFactorPose3(xi, xj, gtsam.Pose3(), gtsam.noiseModel.Diagonal.Sigmas(sig))


def nonholonomic_error(pose: gtsam.Pose3, vel_enu: np.ndarray) -> np.ndarray:
    u = pose.rotation().matrix().T @ np.asarray(vel_enu, float)
    return u[1:3]


def nonholonomic_factor(x: int, v: int, sigma_m_s: float) -> gtsam.CustomFactor:
    noise = gtsam.noiseModel.Isotropic.Sigma(2, sigma_m_s)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list[np.ndarray] | None) -> np.ndarray:
        k = this.keys()
        pose = values.atPose3(k[0])
        vel = values.atPoint3(k[1])
        r = pose.rotation().matrix()
        u = r.T @ vel
        if H is not None:
            H[0] = np.hstack([skew(u), np.zeros((3, 3))])[1:3]
            H[1] = r.T[1:3]
        return u[1:3]

    return gtsam.CustomFactor(noise, [x, v], error)


def clock_bias_factor(ci: int, cj: int, di: int, dt_s: float, q_bias_s2_s: float) -> gtsam.CustomFactor:
    noise = gtsam.noiseModel.Isotropic.Sigma(1, np.sqrt(q_bias_s2_s * dt_s))

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list[np.ndarray] | None) -> np.ndarray:
        k = this.keys()
        a, b, d = values.atDouble(k[0]), values.atDouble(k[1]), values.atDouble(k[2])
        if H is not None:
            H[0] = np.array([[-1.0]])
            H[1] = np.array([[1.0]])
            H[2] = np.array([[-dt_s]])
        return np.array([b - a - d * dt_s])

    return gtsam.CustomFactor(noise, [ci, cj, di], error)


def clock_drift_factor(di: int, dj: int, dt_s: float, q_drift_s2_s3: float) -> gtsam.NonlinearFactor:
    return gtsam.BetweenFactorDouble(di, dj, 0.0,
                                     gtsam.noiseModel.Isotropic.Sigma(1, np.sqrt(q_drift_s2_s3 * dt_s)))


def free_motion_factor(xi: int, vi: int, xj: int, vj: int, bi: int, dt_s: float,
                       accel_psd_m2_s3: float, rot_psd_rad2_s: float, steps: int = 10) -> gtsam.NonlinearFactor:
    """Native constant-velocity + attitude-random-walk factor (ImuFactor, zero gravity/input)."""
    params = gtsam.PreintegrationParams(np.zeros(3))
    params.setAccelerometerCovariance(np.eye(3) * accel_psd_m2_s3)
    params.setGyroscopeCovariance(np.eye(3) * rot_psd_rad2_s)
    params.setIntegrationCovariance(np.eye(3) * 1e-9)
    pim = gtsam.PreintegratedImuMeasurements(params, gtsam.imuBias.ConstantBias())
    h = dt_s / steps
    for _ in range(steps):
        pim.integrateMeasurement(np.zeros(3), np.zeros(3), h)
    return gtsam.ImuFactor(xi, vi, xj, vj, bi, pim)


def zero_bias_prior(bi: int, sigma: float = 1e-6) -> gtsam.NonlinearFactor:
    """Pins the (unused) bias of a ``free_motion_factor`` at zero."""
    return gtsam.PriorFactorConstantBias(bi, gtsam.imuBias.ConstantBias(),
                                         gtsam.noiseModel.Isotropic.Sigma(6, sigma))


def clock_second_difference_factor(ci: int, cj: int, ck: int, dt_ij: float, dt_jk: float,
                                   q_bias_s2_s: float, q_drift_s2_s3: float,
                                   x0: tuple[float, float, float]) -> gtsam.NonlinearFactor:
    """Change of the clock rate over two intervals, linear in the three biases (seconds)."""
    a = np.array([1.0 / dt_ij, -(1.0 / dt_ij + 1.0 / dt_jk), 1.0 / dt_jk])
    var = q_drift_s2_s3 * 0.5 * (dt_ij + dt_jk) + q_bias_s2_s * (1.0 / dt_ij + 1.0 / dt_jk)
    lin = gtsam.Values()
    for key, val in zip((ci, cj, ck), x0):
        lin.insert(key, float(val))
    b = -float(a @ np.asarray(x0, float))
    jf = gtsam.JacobianFactor(ci, a[0:1].reshape(1, 1), cj, a[1:2].reshape(1, 1), ck, a[2:3].reshape(1, 1),
                              np.array([b]), gtsam.noiseModel.Isotropic.Sigma(1, np.sqrt(var)))
    return gtsam.LinearContainerFactor(jf, lin)
