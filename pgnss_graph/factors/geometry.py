"""Small Lie-group helpers shared by the factors (GTSAM conventions).

Pose3 tangent vectors are [omega (rotation), nu (translation in the body frame)] and the
retraction is right-multiplicative: T' = T Exp(xi), so dt/dnu = R and dR/domega = R [.]x.
"""

from __future__ import annotations

import gtsam
import numpy as np

from ..frames import EnuFrame


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def ecef_T_enu(frame: EnuFrame) -> gtsam.Pose3:
    """The ENU frame's pose in ECEF (rotation R_ecef_enu, origin)."""
    return gtsam.Pose3(gtsam.Rot3(frame.R_enu_ecef.T), frame.origin_ecef_m)


def antenna_position(pose: gtsam.Pose3, lever_arm_body_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Antenna position in the pose's frame and its Jacobian (3, 6) w.r.t. the pose tangent."""
    r = pose.rotation().matrix()
    p = pose.translation() + r @ lever_arm_body_m
    jac = np.hstack([-r @ skew(lever_arm_body_m), r])
    return p, jac


def numerical_jacobian(f, x0: list, i: int, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of f(*x) w.r.t. argument i along its tangent space.

    Arguments may be gtsam.Pose3 (retract with Exp), numpy vectors or floats.
    """
    x = list(x0)
    base = x[i]
    if isinstance(base, gtsam.Pose3):
        n = 6
        def moved(d):
            return base.retract(d)
    elif isinstance(base, float):
        n = 1
        def moved(d):
            return base + float(d[0])
    else:
        n = len(base)
        def moved(d):
            return np.asarray(base, float) + d
    cols = []
    for j in range(n):
        d = np.zeros(n)
        d[j] = eps
        x[i] = moved(d)
        fp = np.atleast_1d(f(*x))
        x[i] = moved(-d)
        fm = np.atleast_1d(f(*x))
        cols.append((fp - fm) / (2 * eps))
    x[i] = base
    return np.column_stack(cols)
