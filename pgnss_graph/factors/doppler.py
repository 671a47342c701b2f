"""Doppler (pseudorange-rate) factor on the body velocity and the receiver clock drift.

Model (m/s): the measured Doppler D (Hz) gives the pseudorange rate -lambda D, and

    e = los . (v_sat - v_ant) + c (d_rx - d_sat) - (-lambda D),    v_ant = R_ecef_enu v_enu

with los the unit vector from the antenna to the satellite (ECEF), d_rx the receiver clock drift
(s/s, a state shared by all constellations: one oscillator) and d_sat the satellite's. The
antenna's rotation-induced velocity (omega x lever) is neglected (centimetres per second).

GTSAM's native ``DopplerFactorArm`` computes the same model with the receiver drift written as
the difference of two consecutive clock-bias states over dt (and the line of sight from a given
approximate antenna position); the tests show the two agree. The graph uses the native factor
(``native_doppler_factor``): a Python CustomFactor costs a copy of the optimiser's whole Values
per call, which a batch over hours of 1 Hz data cannot afford (``benchmarks/bench_graph.py``).
"""

from __future__ import annotations

import gtsam
import numpy as np

from ..gnss.constants import C_M_S
from .geometry import antenna_position


def doppler_error(pose_enu_body: gtsam.Pose3, vel_enu: np.ndarray, drift_s_s: float,
                  range_rate_m_s: float, sat_ecef_m: np.ndarray, sat_vel_ecef_m_s: np.ndarray,
                  sat_drift_s_s: float, lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3) -> np.ndarray:
    """Predicted minus measured pseudorange rate (1,), m/s."""
    p_enu, _ = antenna_position(pose_enu_body, lever_arm_m)
    p = ecef_T_enu.transformFrom(p_enu)
    d = np.asarray(sat_ecef_m) - p
    los = d / np.linalg.norm(d)
    v_ant = ecef_T_enu.rotation().matrix() @ np.asarray(vel_enu, float)
    return np.array([los @ (np.asarray(sat_vel_ecef_m_s) - v_ant) + C_M_S * (drift_s_s - sat_drift_s_s)
                     - range_rate_m_s])


def doppler_factor(pose_key: int, vel_key: int, drift_key: int, range_rate_m_s: float,
                   sat_ecef_m: np.ndarray, sat_vel_ecef_m_s: np.ndarray, sat_drift_s_s: float,
                   lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3,
                   noise: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """CustomFactor with analytic Jacobians on (pose, velocity, drift)."""
    sat = np.asarray(sat_ecef_m, float)
    sv = np.asarray(sat_vel_ecef_m_s, float)
    lever = np.asarray(lever_arm_m, float)
    r_ecef_enu = ecef_T_enu.rotation().matrix()

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list[np.ndarray] | None) -> np.ndarray:
        k = this.keys()
        pose = values.atPose3(k[0])
        v = values.atPoint3(k[1])
        drift = values.atDouble(k[2])
        p_enu, j_pose = antenna_position(pose, lever)
        p = ecef_T_enu.transformFrom(p_enu)
        d = sat - p
        rho = np.linalg.norm(d)
        los = d / rho
        dv = sv - r_ecef_enu @ v
        if H is not None:
            # d(los . dv)/dp = -(dv - los (los . dv)) / rho
            g_p = -(dv - los * (los @ dv)) / rho
            H[0] = (g_p @ r_ecef_enu @ j_pose).reshape(1, 6)
            H[1] = (-los @ r_ecef_enu).reshape(1, 3)
            H[2] = np.array([[C_M_S]])
        return np.array([los @ dv + C_M_S * (drift - sat_drift_s_s) - range_rate_m_s])

    return gtsam.CustomFactor(noise, [pose_key, vel_key, drift_key], error)


def native_doppler_factor(pose_key: int, vel_key: int, clk_prev_key: int, clk_key: int,
                          range_rate_m_s: float, wavelength_m: float, sat_ecef_m: np.ndarray,
                          sat_vel_ecef_m_s: np.ndarray, sat_drift_s_s: float, approx_ant_ecef_m: np.ndarray,
                          lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3, dt_s: float,
                          noise: gtsam.noiseModel.Base) -> gtsam.NonlinearFactor:
    """GTSAM's DopplerFactorArm: drift = (c_k - c_prev) / dt; Doppler in Hz = -rate / lambda."""
    return gtsam.DopplerFactorArm(pose_key, vel_key, clk_prev_key, clk_key, float(-range_rate_m_s / wavelength_m),
                                  float(wavelength_m), np.asarray(sat_ecef_m, float),
                                  np.asarray(sat_vel_ecef_m_s, float), np.asarray(approx_ant_ecef_m, float),
                                  np.asarray(lever_arm_m, float), ecef_T_enu, np.zeros(3), float(dt_s),
                                  float(sat_drift_s_s), noise)
