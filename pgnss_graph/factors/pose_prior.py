"""City-model pose prior: an absolute pose (or position) with a covariance given in the map frame.

A Pose3 prior's noise lives in the pose's tangent space, [rotation, translation] in the *body*
frame (translation perturbation t' = t + R nu). A position covariance Sigma_map from scan-to-model
matching is in the map (ENU) frame, so it is rotated into the body frame: Sigma_nu = R^T Sigma_map R
(DESIGN 13). The orientation block is a fixed diagonal from configuration. The model is GTSAM's
native ``PriorFactorPose3``.
"""

from __future__ import annotations

import gtsam
import numpy as np


def tangent_covariance(R_map_body: np.ndarray, position_cov_map_m2: np.ndarray,
                       rotation_sigma_rad: np.ndarray) -> np.ndarray:
    """(6, 6) covariance in the Pose3 tangent space [rot, trans] of the prior pose."""
    r = np.asarray(R_map_body, float)
    cov = np.zeros((6, 6))
    cov[:3, :3] = np.diag(np.asarray(rotation_sigma_rad, float) ** 2)
    cov[3:, 3:] = r.T @ np.asarray(position_cov_map_m2, float) @ r
    return 0.5 * (cov + cov.T)


def pose_prior_factor(x: int, T_map_body: gtsam.Pose3, position_cov_map_m2: np.ndarray,
                      rotation_sigma_rad: np.ndarray,
                      robust: gtsam.noiseModel.mEstimator.Base | None = None) -> gtsam.NonlinearFactor:
    cov = tangent_covariance(T_map_body.rotation().matrix(), position_cov_map_m2, rotation_sigma_rad)
    noise = gtsam.noiseModel.Gaussian.Covariance(cov)
    if robust is not None:
        noise = gtsam.noiseModel.Robust.Create(robust, noise)
    return gtsam.PriorFactorPose3(x, T_map_body, noise)


def position_prior_factor(x: int, p_map_m: np.ndarray, position_cov_map_m2: np.ndarray,
                          robust: gtsam.noiseModel.mEstimator.Base | None = None) -> gtsam.NonlinearFactor:
    """Position-only prior on a Pose3 (native ``PoseTranslationPrior``): map-frame covariance,
    rotated into the body frame at linearisation inside GTSAM's own Jacobian."""
    noise = gtsam.noiseModel.Gaussian.Covariance(np.asarray(position_cov_map_m2, float))
    if robust is not None:
        noise = gtsam.noiseModel.Robust.Create(robust, noise)
    return gtsam.PoseTranslationPrior3D(x, gtsam.Point3(*p_map_m), noise)
