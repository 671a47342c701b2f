"""Double-differenced pseudoranges against a base station, with their dense covariance.

For one epoch and constellation with reference satellite r and others s, the double difference
DD_s = (pr_u,s - pr_b,s) - (pr_u,r - pr_b,r) removes both receiver clocks, the satellite clocks
and, over short baselines, the atmosphere and broadcast errors. With independent per-satellite
noise R_u, R_b the DD vector has the dense covariance A blkdiag(R_u, R_b) A^T (DESIGN 3).

Carrying it exactly does not need a dense factor: between-receiver single differences
SD_s = pr_u,s - corr_s (corr_s: the base's pseudorange minus its modelled range, i.e. its clock
plus common errors) with *diagonal* noise R_u + R_b, plus one free rover-minus-base clock
difference per epoch and constellation, is the same information: eliminating that clock yields
exactly the DD with its dense covariance. The SD form is a native ``PseudorangeFactorArm`` per
satellite (so the graph uses it); ``double_difference_factor`` is the explicit dense DD as a
CustomFactor, used by the test that proves the two equal and available for direct use.
"""

from __future__ import annotations

import gtsam
import numpy as np

from ..gnss.constants import C_M_S
from ..gnss.geometry import geometric_range_m, range_gradient
from .geometry import antenna_position
from .pseudorange import pseudorange_factor


def single_difference_factor(pose_key: int, clock_diff_key: int, sd_m: float, sat_ecef_m: np.ndarray,
                             sat_clk_s: float, lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3,
                             sigma_m: float) -> gtsam.NonlinearFactor:
    """One SD measurement pr_rover - corr_base (rover troposphere removed) on (pose, clock diff)."""
    return pseudorange_factor(pose_key, clock_diff_key, sd_m, sat_ecef_m, sat_clk_s, lever_arm_m,
                              ecef_T_enu, gtsam.noiseModel.Isotropic.Sigma(1, sigma_m))


def dd_matrix(n: int, ref: int) -> np.ndarray:
    """(n-1, n) single-difference -> double-difference operator with reference index ``ref``."""
    a = np.eye(n)
    a[:, ref] -= 1.0
    return np.delete(a, ref, axis=0)


def dd_covariance(var_rover_m2: np.ndarray, var_base_m2: np.ndarray, ref: int) -> np.ndarray:
    """Dense DD covariance A (R_u + R_b) A^T from per-satellite variances (n,)."""
    a = dd_matrix(len(var_rover_m2), ref)
    return a @ np.diag(np.asarray(var_rover_m2) + np.asarray(var_base_m2)) @ a.T


def dd_error(pose: gtsam.Pose3, sd_m: np.ndarray, sat_ecef_m: np.ndarray, sat_clk_s: np.ndarray,
             lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3, ref: int) -> np.ndarray:
    """Predicted minus measured DD vector (n-1,): the receiver and satellite clocks cancel."""
    p_enu, _ = antenna_position(pose, lever_arm_m)
    rng, _ = geometric_range_m(np.asarray(sat_ecef_m), ecef_T_enu.transformFrom(p_enu))
    pred_sd = rng - C_M_S * np.asarray(sat_clk_s)
    return dd_matrix(len(sd_m), ref) @ (pred_sd - np.asarray(sd_m))


def double_difference_factor(pose_key: int, sd_m: np.ndarray, sat_ecef_m: np.ndarray,
                             sat_clk_s: np.ndarray, var_rover_m2: np.ndarray, var_base_m2: np.ndarray,
                             lever_arm_m: np.ndarray, ecef_T_enu: gtsam.Pose3, ref: int) -> gtsam.CustomFactor:
    """One epoch/constellation DD vector on the pose with its dense covariance."""
    sats = np.asarray(sat_ecef_m, float)
    clk = np.asarray(sat_clk_s, float)
    sd = np.asarray(sd_m, float)
    lever = np.asarray(lever_arm_m, float)
    r_ecef_enu = ecef_T_enu.rotation().matrix()
    a = dd_matrix(len(sd), ref)
    noise = gtsam.noiseModel.Gaussian.Covariance(dd_covariance(var_rover_m2, var_base_m2, ref))

    def error(this: gtsam.CustomFactor, values: gtsam.Values, H: list[np.ndarray] | None) -> np.ndarray:
        pose = values.atPose3(this.keys()[0])
        p_enu, j_pose = antenna_position(pose, lever)
        rng, los = geometric_range_m(sats, ecef_T_enu.transformFrom(p_enu))
        if H is not None:
            H[0] = a @ range_gradient(sats, los) @ r_ecef_enu @ j_pose
        return a @ (rng - C_M_S * clk - sd)

    return gtsam.CustomFactor(noise, [pose_key], error)
