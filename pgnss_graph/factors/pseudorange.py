"""Pseudorange factor on an ENU pose with an antenna lever arm and a per-constellation clock.

Model (metres), with the measurement already corrected for ionosphere, troposphere and, where the
perception front end found a reflector, the NLOS excess path:

    e = |r_sat - r_ant| + sagnac + c (dt_sys - dts) - pr_corr,   r_ant = T_ecef_enu (T_enu_body lever)

GTSAM 4.3's native ``PseudorangeFactorArm`` computes exactly this (receiver clock in seconds,
Sagnac term inside), so the graph uses it; ``pseudorange_error`` is the explicit model the tests
compare it with, and ``custom_pseudorange_factor`` is a Python version kept for that comparison
and for benchmarking the native-versus-Python cost.
"""

from __future__ import annotations

import gtsam
import numpy as np

from ..gnss.constants import C_M_S
from ..gnss.geometry import geometric_range_m, range_gradient
from .geometry import antenna_position


def pseudorange_error(pose_enu_body: gtsam.Pose3, clk_s: float, pr_corr_m: float, sat_ecef_m: np.ndarray,
                      sat_clk_s: float, lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3) -> np.ndarray:
    """Predicted minus measured pseudorange (1,), metres."""
    p_enu, _ = antenna_position(pose_enu_body, lever_arm_m)
    p_ecef = ecef_T_enu.transformFrom(p_enu)
    rng, _ = geometric_range_m(np.asarray(sat_ecef_m)[None, :], p_ecef)
    return np.array([rng[0] + C_M_S * (clk_s - sat_clk_s) - pr_corr_m])


def pseudorange_factor(pose_key: int, clock_key: int, pr_corr_m: float, sat_ecef_m: np.ndarray,
                       sat_clk_s: float, lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3,
                       noise: gtsam.noiseModel.Base) -> gtsam.NonlinearFactor:
    """The native GTSAM factor for this model."""
    return gtsam.PseudorangeFactorArm(pose_key, clock_key, float(pr_corr_m), np.asarray(sat_ecef_m, float),
                                      np.asarray(lever_arm_m, float), ecef_T_enu, float(sat_clk_s), noise)


def custom_pseudorange_factor(pose_key: int, clock_key: int, pr_corr_m: float, sat_ecef_m: np.ndarray,
                              sat_clk_s: float, lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3,
                              noise: gtsam.noiseModel.Base) -> gtsam.CustomFactor:
    """The same model as a Python CustomFactor with analytic Jacobians."""
    sat = np.asarray(sat_ecef_m, float)
    lever = np.asarray(lever_arm_m, float)
    r_ecef_enu = ecef_T_enu.rotation().matrix()

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list[np.ndarray] | None) -> np.ndarray:
        pose = values.atPose3(this.keys()[0])
        clk = values.atDouble(this.keys()[1])
        p_enu, j_pose = antenna_position(pose, lever)
        p_ecef = ecef_T_enu.transformFrom(p_enu)
        rng, los = geometric_range_m(sat[None, :], p_ecef)
        if H is not None:
            g = range_gradient(sat, los)[0]
            H[0] = (g @ r_ecef_enu @ j_pose).reshape(1, 6)
            H[1] = np.array([[C_M_S]])
        return np.array([rng[0] + C_M_S * (clk - sat_clk_s) - pr_corr_m])

    return gtsam.CustomFactor(noise, [pose_key, clock_key], error)
