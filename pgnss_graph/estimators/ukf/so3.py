"""SO(3) maps, batched over sigma points (written out in numpy: scipy's ``Rotation`` costs
~50 us per call in overhead alone, and these run on every sigma point of every IMU step)."""

from __future__ import annotations

import gtsam
import numpy as np
from scipy.spatial.transform import Rotation


def _hat(phi: np.ndarray) -> np.ndarray:
    """(m, 3) -> (m, 3, 3) skew-symmetric matrices."""
    K = np.zeros(phi.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -phi[..., 2], phi[..., 1], -phi[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = phi[..., 2], -phi[..., 1], phi[..., 0]
    return K


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) -> rotation matrices (..., 3, 3) (Rodrigues; series near 0).

    Written out in numpy because it runs on every sigma point of every IMU step: scipy's
    ``Rotation`` costs ~50 us per call in overhead alone."""
    phi = np.asarray(phi, float)
    shape = phi.shape[:-1]
    f = phi.reshape(-1, 3)
    th2 = np.einsum("ni,ni->n", f, f)
    th = np.sqrt(th2)
    small = th < 1e-4
    ts = np.where(small, 1.0, th)
    A = np.where(small, 1.0 - th2 / 6.0, np.sin(ts) / ts)
    B = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
    # K^2 = phi phi^T - theta^2 I for K = [phi]x
    R = B[:, None, None] * (f[:, :, None] * f[:, None, :]) + A[:, None, None] * _hat(f)
    R += (1.0 - B * th2)[:, None, None] * np.eye(3)
    return R.reshape(shape + (3, 3))


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> rotation vectors (..., 3), angle in [0, pi].

    theta = atan2(|v| / 2, (tr R - 1) / 2) with v = vee(R - R^T) is accurate down to zero;
    within 1e-3 rad of pi, where v vanishes, scipy's quaternion route takes over."""
    R = np.asarray(R, float)
    shape = R.shape[:-2]
    M = R.reshape(-1, 3, 3)
    v = np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=-1)
    c = 0.5 * (np.trace(M, axis1=1, axis2=2) - 1.0)
    nv = np.linalg.norm(v, axis=-1)
    th = np.arctan2(0.5 * nv, c)
    small = nv < 1e-10
    scale = np.where(small, 0.5, th / np.where(small, 1.0, nv))
    out = scale[:, None] * v
    near_pi = th > np.pi - 1e-3
    if near_pi.any():
        out[near_pi] = Rotation.from_matrix(M[near_pi]).as_rotvec()
    return out.reshape(shape + (3,))


def rotation_mean(R: np.ndarray, w: np.ndarray, R0: np.ndarray | None = None, tol: float = 1e-12,
                  max_iter: int = 50) -> np.ndarray:
    """Weighted intrinsic mean on SO(3) by fixed-point iteration.

    Solves sum_i w_i Log(M^T R_i) = 0 for M, starting from ``R0`` (default the first
    rotation): M <- M Exp(sum_i w_i Log(M^T R_i)). The weights must sum to one; negative
    weights (unscented transform with lambda < 0) are allowed, since the update is the weighted
    tangent mean, not a convex combination.

    Parameters
    ----------
    R : (m, 3, 3) rotations;  w : (m,) weights;  R0 : (3, 3) starting point

    Returns
    -------
    (3, 3) mean rotation
    """
    R = np.asarray(R, float)
    w = np.asarray(w, float)
    M = np.array(R[0] if R0 is None else R0, float)
    for _ in range(max_iter):
        e = so3_log(np.einsum("ji,njk->nik", M, R))
        d = w @ e
        M = M @ so3_exp(d)
        if np.linalg.norm(d) < tol:
            break
    return M


def rot_matrix(q: np.ndarray | gtsam.Rot3) -> np.ndarray:
    """gtsam.Rot3, (3, 3) matrix or (4,) quaternion x, y, z, w -> (3, 3)."""
    if isinstance(q, gtsam.Rot3):
        return q.matrix()
    q = np.asarray(q, float)
    if q.shape == (4,):
        return Rotation.from_quat(q).as_matrix()
    return q
