"""LiDAR odometry factor: a relative Pose3 between consecutive states with a full 6x6 covariance.

The model is GTSAM's own ``BetweenFactorPose3`` (error Log(T_ij^-1 T_i^-1 T_j), tangent order
[rotation, translation]); the odometry front end supplies T_ij = T_i^-1 T_j and its covariance
in that tangent space.
"""

from __future__ import annotations

import gtsam
import numpy as np


def lidar_odometry_factor(xi: int, xj: int, T_i_j: gtsam.Pose3, covariance_6x6: np.ndarray,
                          robust: gtsam.noiseModel.mEstimator.Base | None = None) -> gtsam.NonlinearFactor:
    """Relative pose factor; ``covariance_6x6`` in [rot (rad), trans (m)] order, body frame of i."""
    cov = np.asarray(covariance_6x6, float)
    if cov.shape != (6, 6) or not np.allclose(cov, cov.T) or np.min(np.linalg.eigvalsh(cov)) <= 0:
        raise ValueError("LiDAR odometry covariance must be a symmetric positive-definite 6x6 matrix")
    noise = gtsam.noiseModel.Gaussian.Covariance(cov)
    if robust is not None:
        noise = gtsam.noiseModel.Robust.Create(robust, noise)
    return gtsam.BetweenFactorPose3(xi, xj, T_i_j, noise)


def between_error(pose_i: gtsam.Pose3, pose_j: gtsam.Pose3, T_i_j: gtsam.Pose3) -> np.ndarray:
    """The explicit error Log(T_ij^-1 T_i^-1 T_j) (6,), for tests."""
    return gtsam.Pose3.Logmap(T_i_j.inverse().compose(pose_i.inverse().compose(pose_j)))
