"""Estimator output shared by every estimator (graph batch, fixed-lag, UKF)."""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from ..frames import EnuFrame


@dataclass
class TrajectoryEstimate:
    """Per-epoch estimates.

    Attributes
    ----------
    t_s : (n,) GPS seconds (nominal epoch times)
    pos_enu_m : (n, 3) body origin in ENU;  quat_xyzw : (n, 4) ENU<-body rotation
    vel_enu_m_s : (n, 3)
    antenna_ecef_m : (n, 3) antenna position (body position + R lever arm), ECEF
    cov_antenna_enu_m2 : (n, 3, 3) or None: position covariance in ENU
    clocks_s : constellation -> (n,) receiver clock
    available : (n,) an estimate exists for the epoch
    latency_s : (n,) processing time of each epoch (online estimators), NaN otherwise
    """

    t_s: np.ndarray
    pos_enu_m: np.ndarray
    quat_xyzw: np.ndarray
    vel_enu_m_s: np.ndarray
    antenna_ecef_m: np.ndarray
    cov_antenna_enu_m2: np.ndarray | None
    clocks_s: dict[str, np.ndarray]
    available: np.ndarray
    latency_s: np.ndarray
    method: str = ""
    runtime_s: float = 0.0
    info: dict = field(default_factory=dict)

    @classmethod
    def from_poses(cls, t_s: np.ndarray, poses: list[gtsam.Pose3 | None], vels: np.ndarray,
                   clocks: dict[str, np.ndarray], frame: EnuFrame, lever_arm_m: np.ndarray,
                   cov: np.ndarray | None = None, latency: np.ndarray | None = None,
                   method: str = "") -> "TrajectoryEstimate":
        n = len(poses)
        pos = np.full((n, 3), np.nan)
        quat = np.full((n, 4), np.nan)
        ant = np.full((n, 3), np.nan)
        for i, p in enumerate(poses):
            if p is None:
                continue
            pos[i] = p.translation()
            q = p.rotation().toQuaternion()
            quat[i] = [q.x(), q.y(), q.z(), q.w()]
            ant[i] = frame.to_ecef(p.transformFrom(lever_arm_m))
        avail = np.isfinite(ant).all(axis=1)
        return cls(np.asarray(t_s, float), pos, quat, np.asarray(vels, float), ant, cov, clocks, avail,
                   np.full(n, np.nan) if latency is None else latency, method)
