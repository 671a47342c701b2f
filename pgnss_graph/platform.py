"""The platform: where the sensors sit and which frame and constellations the estimators use.

One object replaces the clump of arguments (frame, lever arm, systems, extrinsics) that every
estimator once took separately.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .frames import EnuFrame


@dataclass(frozen=True)
class Platform:
    """Frames and extrinsics of one vehicle.

    Attributes
    ----------
    frame : the local ENU frame the states live in
    lever_arm_m : (3,) GNSS antenna in the body frame, metres
    systems : constellations with a receiver clock state (letters, e.g. ('G', 'C'))
    T_body_lidar : (4, 4) LiDAR pose in the body frame, or None (no LiDAR)
    R_body_imu : (3, 3) IMU axes in the body frame
    """

    frame: EnuFrame
    lever_arm_m: np.ndarray
    systems: tuple[str, ...]
    T_body_lidar: np.ndarray | None = None
    R_body_imu: np.ndarray = field(default_factory=lambda: np.eye(3))

    def antenna_enu(self, R_enu_body: np.ndarray, t_enu_body_m: np.ndarray) -> np.ndarray:
        return np.asarray(t_enu_body_m, float) + np.asarray(R_enu_body, float) @ np.asarray(self.lever_arm_m, float)


def pose_matrix(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) homogeneous transform from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.asarray(R, float), np.asarray(t, float)
    return T


__all__ = ["Platform", "pose_matrix"]
