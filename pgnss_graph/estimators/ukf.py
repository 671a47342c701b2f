"""The reference Unscented Kalman Filter of Shetty & Gao, section VI (S(23)-(32)).

State (S(23)), all in the local ENU frame of :class:`~pgnss_graph.frames.EnuFrame`:

==============  =====  =================================================================
block           dim    meaning
==============  =====  =================================================================
``p``           3      body-origin position, ENU metres
``v``           3      body velocity, ENU m/s
``theta``       3      R = R_enu_body (quaternion q_ug of the paper), perturbed on the right:
                       R = R_hat Exp(delta), delta in the body frame (GTSAM's convention)
``b_w``         3      gyroscope bias, body frame, rad/s
``b_a``         3      accelerometer bias, body frame, m/s^2
``theta_ig``    3      R_ig: IMU-orientation reference frame <- ENU (q_ig of the paper), right
                       perturbation; the AHRS orientation measures R_ig R_enu_body (S(30))
``clone_p``     3      (between epochs) position of the previous GNSS epoch, see below
``clone_theta`` 3      (between epochs) R_enu_body of the previous GNSS epoch
==============  =====  =================================================================

The filter is an *error-state* UKF on the manifold: sigma points are the nominal state
retracted by the columns of sqrt((n + lambda) P) in the 18- (or 24-) dimensional tangent space
(rotations by R Exp(delta)); means of propagated rotations are iterative weighted averages on
SO(3) (:func:`rotation_mean`) and deviations are Log(R_mean^T R_i). Everything that is a vector
(including the generic case, used by the linear-Gaussian test) goes through the same code.

Prediction (S(24)-(25)): the IMU rates and specific forces drive the kinematics of every sigma
point, R' = R Exp((w_m - b_w - R^T w_ie) dt), a = R (a_m - b_a) + g, p' = p + v dt + a dt^2 / 2,
v' = v + a dt (g = (0, 0, -9.80665) m/s^2 as in :mod:`pgnss_graph.sim.imu`; w_ie is the Earth
rate, which a tactical gyro sees and the ENU frame does not rotate with). Process noise is
additive in the tangent space, from the noise densities (white-noise acceleration couples p and
v). Consecutive IMU samples within ``predict_interval_s`` share one unscented transform (each
sigma point is still integrated sample by sample); the rotation-noise leakage into velocity
inside such a chunk is neglected (second order in the chunk length). Without an IMU, a constant-
velocity model with attitude random walk takes its place.

Corrections:

- LiDAR odometry S(26)-(27): the relative pose between the previous and the current epoch. The
  paper relates it to "the previous filter estimate", i.e. holds the previous pose fixed; that
  ignores the previous pose's uncertainty and its correlation with the current state, makes the
  filter over-confident, and even makes absolute position look observable without GNSS (see
  :mod:`.observability`). This filter uses **stochastic cloning** instead (Roumeliotis &
  Burdick 2002): after each epoch the pose (p, theta) is copied into the state with its full
  cross-covariance; the next odometry is an ordinary measurement of the pair, error
  Log(T_meas^-1 T_clone^-1 T) (:func:`~pgnss_graph.factors.lidar_odometry.between_error`,
  the graph's own model), covariance in the Pose3 tangent [rot, trans]. Passing ``pose_prev``
  reproduces the paper's fixed-previous-pose form.
- City-model matching S(28): position prior on p with the ENU covariance the front end already
  rotated (S(32)). (S(29), an orientation from the match, is not produced by the front end.)
- IMU orientation S(30): Log(R_meas^T R_ig R).
- GNSS double differences S(31) with the dense covariance S(22)/(32): per constellation, the
  reference satellite is the highest-elevation one with a single difference (DESIGN 3); the
  prediction *is* :func:`~pgnss_graph.factors.double_difference.dd_error` on each sigma point's
  pose (exact ranges with the Sagnac term, lever arm) and the covariance
  :func:`~pgnss_graph.factors.double_difference.dd_covariance` (the epoch's ``sd_sigma_m``
  already contains the base variance). The graph (:mod:`.gnss_graph`) carries the same
  information as single differences with a free clock difference; eliminating that clock is
  exactly this DD, whichever satellite is the reference (the update is invariant to the choice).
- Undifferenced pseudoranges (no base): the receiver clock is **eliminated by differencing
  between the satellites of each constellation** (same operator, same functions, with the
  pseudoranges in place of the single differences). That is the same information as one free
  clock per constellation and epoch, and keeps clock states out of the filter; what it gives
  up is the clock's continuity between epochs (a clock model would add a little information).

After an update the mean moves by K nu (retracted on the manifold) and the covariance stays in
the tangent space of the prior mean: the first-order covariance transport of the reset is
neglected, as usual for error-state filters with small corrections.

Innovation gating: each update can be rejected by its normalised innovation squared
(``gate_probability``); the GNSS updates then exclude the worst satellite and retry.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Literal, Optional, Sequence

import gtsam
import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.spatial.transform import Rotation

from ..datasets.ros_messages import unix_ns_to_gps
from ..errors import SolverError
from ..factors.double_difference import dd_covariance, dd_error
from ..factors.geometry import ecef_T_enu, skew
from ..factors.lidar_odometry import between_error
from ..frames import EnuFrame, ecef_to_geodetic
from ..gnss.constants import C_M_S, OMEGA_E_GPS_RAD_S
from ..gnss.epochs import GnssEpoch
from ..gnss.geometry import geometric_range_m
from ..sim.imu import GRAVITY_M_S2
from .result import TrajectoryEstimate

GRAVITY_ENU_M_S2 = np.array([0.0, 0.0, -GRAVITY_M_S2])


# ---------------------------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------------------------
class UkfSettings(BaseModel):
    """Noise, initialisation and unscented-transform settings of the reference UKF.

    Noise densities are continuous-time (per sqrt(Hz)); the defaults are a consumer-grade MEMS
    IMU (the simulator's ``consumer`` grade), deliberately not optimistic.
    """

    model_config = ConfigDict(extra="forbid")
    # IMU noise (body frame)
    gyro_noise_rad_s_sqrt_hz: float = Field(3.0e-4, gt=0)
    accel_noise_m_s2_sqrt_hz: float = Field(4.0e-3, gt=0)
    gyro_bias_rw_rad_s2_sqrt_hz: float = Field(4.0e-5, gt=0)
    accel_bias_rw_m_s3_sqrt_hz: float = Field(4.0e-4, gt=0)
    imu_offset_rw_rad_sqrt_s: float = Field(1.0e-4, gt=0, description="random walk of q_ig")
    earth_rate: bool = Field(True, description="remove the Earth rotation seen by the gyro")
    predict_interval_s: float = Field(0.02, ge=0, description="IMU samples sharing one unscented "
                                      "transform (0: one per sample)")
    # no-IMU prediction (constant velocity, attitude random walk)
    cv_accel_psd_m2_s3: float = Field(1.0, gt=0)
    cv_rot_psd_rad2_s: float = Field(0.05, gt=0)
    # initial standard deviations
    init_pos_sigma_m: float = Field(20.0, gt=0, description="averaged SPP at the start: urban "
                                    "snapshot fixes are tens of metres off (the paper starts in open sky)")
    init_vel_sigma_m_s: float = Field(0.3, gt=0)
    init_roll_pitch_sigma_rad: float = Field(0.03, gt=0)
    init_yaw_sigma_rad: float = Field(0.1, gt=0, description="yaw from the IMU orientation")
    init_gyro_bias_sigma_rad_s: float = Field(0.005, gt=0)
    init_accel_bias_sigma_m_s2: float = Field(0.1, gt=0)
    init_imu_offset_roll_pitch_sigma_rad: float = Field(0.02, gt=0)
    init_imu_offset_yaw_sigma_rad: float = Field(0.1, gt=0)
    # initialisation (S VI-C: static start, averaged GNSS and IMU)
    static_init_s: float = Field(2.0, ge=0, description="averaging window at the start")
    heading_min_speed_m_s: float = Field(1.5, gt=0, description="Doppler speed for a heading")
    heading_init_distance_m: float = Field(15.0, gt=0, description="GNSS displacement for a heading")
    # measurements
    use_imu_orientation: bool = True
    orientation_sigma_rad: tuple[float, float, float] = (0.02, 0.02, 0.05)
    use_odometry: bool = True
    use_city_model: bool = True
    use_gnss: bool = True
    # unscented transform (scaled, Van der Merwe)
    alpha: float = Field(0.5, gt=0, le=1)
    beta: float = Field(2.0, ge=0)
    kappa: float = 0.0
    gate_probability: Optional[float] = Field(0.9999, gt=0, lt=1, description="None: no gating")
    max_exclusions: int = Field(3, ge=0, description="GNSS satellites excluded per epoch, at most")


# ---------------------------------------------------------------------------------------------
# SO(3), batched
# ---------------------------------------------------------------------------------------------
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


def _rot_matrix(q: np.ndarray | gtsam.Rot3) -> np.ndarray:
    """gtsam.Rot3, (3, 3) matrix or (4,) quaternion x, y, z, w -> (3, 3)."""
    if isinstance(q, gtsam.Rot3):
        return q.matrix()
    q = np.asarray(q, float)
    if q.shape == (4,):
        return Rotation.from_quat(q).as_matrix()
    return q


# ---------------------------------------------------------------------------------------------
# Manifold state: vector blocks and SO(3) blocks
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Block:
    """One block of the state: ``kind`` 'vec' (``size`` entries) or 'rot' (SO(3), tangent 3)."""

    name: str
    kind: Literal["vec", "rot"]
    size: int = 3


class StateLayout:
    """Where each block lives in the tangent vector and in the nominal storage.

    The nominal state is stored as ``vec`` (nv,) (all vector blocks, in order) and ``rots``
    (nr, 3, 3); the tangent vector (dim,) has the blocks in declaration order.
    """

    def __init__(self, blocks: Sequence[Block]) -> None:
        self.blocks = list(blocks)
        self.tangent: dict[str, slice] = {}
        self.vec_slices: dict[str, slice] = {}
        self.rot_index: dict[str, int] = {}
        t = nv = nr = 0
        vec_t, rot_t = [], []
        for b in self.blocks:
            if b.name in self.tangent:
                raise ValueError(f"duplicate state block {b.name!r}")
            size = 3 if b.kind == "rot" else int(b.size)
            self.tangent[b.name] = slice(t, t + size)
            if b.kind == "vec":
                self.vec_slices[b.name] = slice(nv, nv + size)
                vec_t.extend(range(t, t + size))
                nv += size
            elif b.kind == "rot":
                self.rot_index[b.name] = nr
                rot_t.append(slice(t, t + 3))
                nr += 1
            else:
                raise ValueError(f"unknown block kind {b.kind!r}")
            t += size
        self.dim, self.nv, self.nr = t, nv, nr
        self._vec_t = np.array(vec_t, int)
        self._rot_t = rot_t

    def names(self) -> list[str]:
        return [b.name for b in self.blocks]

    def with_blocks(self, extra: Sequence[Block]) -> "StateLayout":
        return StateLayout(self.blocks + list(extra))

    def without(self, names: Sequence[str]) -> "StateLayout":
        return StateLayout([b for b in self.blocks if b.name not in set(names)])

    def retract(self, x: "State", D: np.ndarray) -> "StateBatch":
        """Sigma points x [+] D_i for tangent offsets D (m, dim)."""
        D = np.atleast_2d(D)
        vec = x.vec[None, :] + D[:, self._vec_t]
        rots = np.empty((D.shape[0], self.nr, 3, 3))
        for r, sl in enumerate(self._rot_t):
            rots[:, r] = x.rots[r] @ so3_exp(D[:, sl])
        return StateBatch(self, vec, rots)

    def local(self, X: "StateBatch", x: "State") -> np.ndarray:
        """Tangent offsets (m, dim) of the points X from x: X_i = x [+] offset_i."""
        m = X.vec.shape[0]
        D = np.empty((m, self.dim))
        D[:, self._vec_t] = X.vec - x.vec[None, :]
        for r, sl in enumerate(self._rot_t):
            D[:, sl] = so3_log(np.einsum("ji,njk->nik", x.rots[r], X.rots[:, r]))
        return D

    def mean(self, X: "StateBatch", w: np.ndarray, x0: "State") -> "State":
        """Weighted mean: arithmetic for vectors, :func:`rotation_mean` for rotations."""
        vec = w @ X.vec
        rots = np.stack([rotation_mean(X.rots[:, r], w, x0.rots[r]) for r in range(self.nr)]) \
            if self.nr else np.zeros((0, 3, 3))
        return State(self, vec, rots)


@dataclass
class State:
    """One nominal state: ``vec`` (nv,), ``rots`` (nr, 3, 3); ``x['name']`` gives a block
    (vector (size,) or rotation matrix (3, 3))."""

    layout: StateLayout
    vec: np.ndarray
    rots: np.ndarray

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.layout.vec_slices:
            return self.vec[self.layout.vec_slices[name]]
        return self.rots[self.layout.rot_index[name]]

    def copy(self) -> "State":
        return State(self.layout, self.vec.copy(), self.rots.copy())


@dataclass
class StateBatch:
    """Many states (sigma points): ``vec`` (m, nv), ``rots`` (m, nr, 3, 3); ``X['name']`` gives
    (m, size) or (m, 3, 3); ``X[i]`` one :class:`State`."""

    layout: StateLayout
    vec: np.ndarray
    rots: np.ndarray

    def __len__(self) -> int:
        return self.vec.shape[0]

    def __getitem__(self, key: str | int) -> np.ndarray | State:
        if isinstance(key, (int, np.integer)):
            return State(self.layout, self.vec[key], self.rots[key])
        if key in self.layout.vec_slices:
            return self.vec[:, self.layout.vec_slices[key]]
        return self.rots[:, self.layout.rot_index[key]]

    def set(self, name: str, value: np.ndarray) -> None:
        if name in self.layout.vec_slices:
            self.vec[:, self.layout.vec_slices[name]] = value
        else:
            self.rots[:, self.layout.rot_index[name]] = value


def vector_layout(n: int, name: str = "x") -> StateLayout:
    """A plain R^n state (the generic/linear case)."""
    return StateLayout([Block(name, "vec", n)])


# ---------------------------------------------------------------------------------------------
# Generic sigma-point filter
# ---------------------------------------------------------------------------------------------
@dataclass
class UpdateInfo:
    """Outcome of one measurement update.

    zhat : (m,) predicted measurement (sigma-point mean);  innovation : (m,) residual(z, zhat)
    S : (m, m) innovation covariance;  nis : normalised innovation squared;  accepted : applied
    """

    zhat: np.ndarray
    innovation: np.ndarray
    S: np.ndarray
    nis: float
    accepted: bool
    label: str = ""
    n_excluded: int = 0

    @property
    def dof(self) -> int:
        return int(self.innovation.size)


def _subtract(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a - b


class SigmaPointFilter:
    """Scaled unscented Kalman filter on a :class:`StateLayout` (vectors and rotations).

    Parameters
    ----------
    layout : the state blocks;  x : nominal state;  P : (dim, dim) tangent covariance
    alpha, beta, kappa : scaled unscented transform (lambda = alpha^2 (n + kappa) - n)
    """

    def __init__(self, layout: StateLayout, x: State, P: np.ndarray, alpha: float = 0.5,
                 beta: float = 2.0, kappa: float = 0.0) -> None:
        self.layout = layout
        self.x = x
        self.P = np.array(P, float)
        if self.P.shape != (layout.dim, layout.dim):
            raise ValueError(f"P must be ({layout.dim}, {layout.dim}), got {self.P.shape}")
        self.alpha, self.beta, self.kappa = float(alpha), float(beta), float(kappa)

    # -- unscented transform ----------------------------------------------------------------
    def weights(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(wm (2n+1,), wc (2n+1,), lambda)."""
        n = self.layout.dim
        lam = self.alpha**2 * (n + self.kappa) - n
        wm = np.full(2 * n + 1, 0.5 / (n + lam))
        wc = wm.copy()
        wm[0] = lam / (n + lam)
        wc[0] = wm[0] + 1.0 - self.alpha**2 + self.beta
        return wm, wc, lam

    def sigma_offsets(self) -> np.ndarray:
        """Tangent offsets (2n+1, n): 0, +columns and -columns of sqrt((n + lambda) P)."""
        n = self.layout.dim
        _, _, lam = self.weights()
        A = (n + lam) * 0.5 * (self.P + self.P.T)
        try:
            L = np.linalg.cholesky(A)
        except np.linalg.LinAlgError:
            # numerically indefinite after many updates: the nearest PSD square root
            vals, vecs = np.linalg.eigh(A)
            L = vecs * np.sqrt(np.clip(vals, 0.0, None))
        return np.vstack([np.zeros(n), L.T, -L.T])

    def sigma_points(self) -> tuple[np.ndarray, StateBatch]:
        D = self.sigma_offsets()
        return D, self.layout.retract(self.x, D)

    def predict(self, f: Callable[[StateBatch], StateBatch], Q: np.ndarray) -> None:
        """Propagate sigma points through ``f`` (batched: StateBatch -> StateBatch) and add the
        tangent process noise ``Q`` (dim, dim)."""
        wm, wc, _ = self.weights()
        _, X = self.sigma_points()
        Y = f(X)
        mean = self.layout.mean(Y, wm, Y[0])
        dY = self.layout.local(Y, mean)
        self.x = mean
        self.P = _sym(dY.T @ (wc[:, None] * dY) + Q)

    def update(self, h: Callable, z: np.ndarray, R: np.ndarray,
               residual: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
               batch: bool = False, gate_probability: float | None = None, label: str = "") -> UpdateInfo:
        """Measurement update.

        Parameters
        ----------
        h : measurement function, State -> (m,) (or StateBatch -> (N, m) with ``batch``)
        z : (m,) measurement;  R : (m, m) its covariance
        residual : (a, b) -> a - b in the measurement space (default subtraction); for angles or
            other wrapped quantities. Manifold-valued measurements are best written as error
            functions (h returns the local coordinates of the prediction around the measurement,
            z = 0), as the GTSAM factors are.
        gate_probability : reject the update when NIS exceeds the chi-square quantile

        Returns
        -------
        UpdateInfo (state and covariance changed only when ``accepted``)
        """
        res = residual or _subtract
        wm, wc, _ = self.weights()
        D, X = self.sigma_points()
        Z = np.asarray(h(X), float) if batch else np.array([np.atleast_1d(h(X[i])) for i in range(len(X))])
        Z = Z.reshape(len(X), -1)
        z = np.atleast_1d(np.asarray(z, float))
        # mean in the chart of the central sigma point (so wrapped residuals average correctly)
        dz0 = np.array([res(Z[i], Z[0]) for i in range(len(Z))]) if residual else Z - Z[0]
        zhat = Z[0] + wm @ dz0
        dZ = np.array([res(Z[i], zhat) for i in range(len(Z))]) if residual else Z - zhat
        S = _sym(dZ.T @ (wc[:, None] * dZ) + np.asarray(R, float))
        Pxz = D.T @ (wc[:, None] * dZ)
        nu = np.atleast_1d(res(z, zhat))
        try:
            nis = float(nu @ np.linalg.solve(S, nu))
        except np.linalg.LinAlgError:
            return UpdateInfo(zhat, nu, S, float("inf"), False, label)
        if gate_probability is not None:
            from scipy.stats import chi2

            if nis > chi2.ppf(gate_probability, nu.size):
                return UpdateInfo(zhat, nu, S, nis, False, label)
        K = np.linalg.solve(S, Pxz.T).T
        self.x = self.layout.retract(self.x, K @ nu)[0]
        self.P = _sym(self.P - K @ S @ K.T)
        return UpdateInfo(zhat, nu, S, nis, True, label)

    # -- state augmentation ------------------------------------------------------------------
    def augment(self, blocks: Sequence[Block], vec: np.ndarray, rots: np.ndarray, J: np.ndarray) -> None:
        """Append blocks whose tangent error is J @ (current tangent error): P grows by
        [[P, P J^T], [J P, J P J^T]] (stochastic cloning when J selects existing blocks)."""
        new = self.layout.with_blocks(blocks)
        x = State(new, np.concatenate([self.x.vec, np.asarray(vec, float).ravel()]),
                  np.concatenate([self.x.rots, np.asarray(rots, float).reshape(-1, 3, 3)]))
        PJ = self.P @ J.T
        self.P = _sym(np.block([[self.P, PJ], [PJ.T, J @ PJ]]))
        self.layout, self.x = new, x

    def marginalize(self, names: Sequence[str]) -> None:
        """Drop blocks (their rows and columns of P: marginalising a Gaussian)."""
        names = [n for n in names if n in self.layout.tangent]
        if not names:
            return
        keep = np.ones(self.layout.dim, bool)
        for n in names:
            keep[self.layout.tangent[n]] = False
        new = self.layout.without(names)
        vec = np.concatenate([self.x[b.name] for b in new.blocks if b.kind == "vec"]) if new.nv else np.zeros(0)
        rots = np.stack([self.x[b.name] for b in new.blocks if b.kind == "rot"]) if new.nr else np.zeros((0, 3, 3))
        self.P = self.P[np.ix_(keep, keep)]
        self.layout, self.x = new, State(new, vec, rots)


def _sym(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + a.T)


# ---------------------------------------------------------------------------------------------
# The navigation UKF
# ---------------------------------------------------------------------------------------------
NAV_BLOCKS = [Block("p", "vec"), Block("v", "vec"), Block("theta", "rot"), Block("b_w", "vec"),
              Block("b_a", "vec"), Block("theta_ig", "rot")]
CLONE_BLOCKS = [Block("clone_p", "vec"), Block("clone_theta", "rot")]


def pose_of(x: State) -> gtsam.Pose3:
    """T_enu_body of a state."""
    return gtsam.Pose3(gtsam.Rot3(x["theta"]), gtsam.Point3(*x["p"]))


def clone_pose_of(x: State) -> gtsam.Pose3:
    return gtsam.Pose3(gtsam.Rot3(x["clone_theta"]), gtsam.Point3(*x["clone_p"]))


@dataclass
class DifferencedModel:
    """Differenced GNSS measurements of one epoch as a UKF measurement.

    h : State -> (m,) predicted-minus-measured differences (dd_error per constellation, stacked)
    R : (m, m) block-diagonal dense covariance;  groups : (system, satellite indices into the
    epoch, reference position within the group) per constellation
    """

    h: Callable[[State], np.ndarray]
    R: np.ndarray
    groups: list[tuple[str, np.ndarray, int]]
    kind: str

    @property
    def dim(self) -> int:
        return int(self.R.shape[0])

    def row_satellites(self) -> list[tuple[int, int]]:
        """(group, epoch satellite index) of each row (the non-reference satellite)."""
        rows = []
        for g, (_, idx, ref) in enumerate(self.groups):
            rows += [(g, int(i)) for j, i in enumerate(idx) if j != ref]
        return rows


def differenced_model(epoch: GnssEpoch, T_ecef_enu: gtsam.Pose3, lever_arm_m: np.ndarray,
                      systems: Sequence[str] | None = None, use_sd: bool = True,
                      exclude: set[int] | frozenset[int] = frozenset()) -> DifferencedModel | None:
    """Build the DD (``use_sd``) or between-satellite pseudorange difference measurement.

    Per constellation in ``systems`` (all of the epoch's when None) with at least two usable
    satellites, the reference is the highest elevation one; satellites in ``exclude`` (epoch
    indices) are left out. Values are ``sd_m``/``sd_sigma_m`` (DD) or ``pr_m``/``pr_sigma_m``
    (clock eliminated by differencing). None when nothing is usable.
    """
    lever = np.asarray(lever_arm_m, float)
    vals = epoch.sd_m if use_sd else epoch.pr_m
    sig = epoch.sd_sigma_m if use_sd else epoch.pr_sigma_m
    if vals is None or sig is None or epoch.n == 0:
        return None
    ok = np.isfinite(vals) & np.isfinite(sig) & (sig > 0)
    if exclude:
        ok[list(exclude)] = False
    groups, covs = [], []
    sys_list = list(dict.fromkeys(str(s) for s in epoch.system)) if systems is None else list(systems)
    for s in sys_list:
        idx = np.nonzero(ok & (epoch.system == s))[0]
        if idx.size < 2:
            continue
        el = np.where(np.isfinite(epoch.el_rad[idx]), epoch.el_rad[idx], -np.inf)
        ref = int(np.argmax(el))
        groups.append((s, idx, ref))
        covs.append(dd_covariance(sig[idx] ** 2, np.zeros(idx.size), ref))
    if not groups:
        return None
    from scipy.linalg import block_diag

    R = block_diag(*covs)
    data = [(np.asarray(vals[idx], float), epoch.sat_pos_ecef_m[idx], epoch.sat_clk_s[idx], ref)
            for _, idx, ref in groups]

    def h(x: State) -> np.ndarray:
        pose = pose_of(x)
        return np.concatenate([dd_error(pose, v, sats, clk, lever, T_ecef_enu, ref)
                               for v, sats, clk, ref in data])

    return DifferencedModel(h, R, groups, "dd" if use_sd else "pr_diff")


class Ukf(SigmaPointFilter):
    """Error-state UKF of Shetty & Gao S(23)-(32) in the ENU frame (see the module docstring).

    Parameters
    ----------
    settings : :class:`UkfSettings`
    p_enu_m, v_enu_m_s : (3,) initial position and velocity
    R_enu_body : (3, 3) (or Rot3 / quaternion xyzw) initial attitude
    b_w, b_a : (3,) initial biases;  R_ig : (3, 3) initial IMU-orientation offset
    P0 : (18, 18) initial covariance (default: diagonal from the settings)
    omega_ie_enu : (3,) Earth rate in ENU (rad/s) removed from the gyro; None: zero
    """

    def __init__(self, settings: UkfSettings, p_enu_m: np.ndarray, v_enu_m_s: np.ndarray,
                 R_enu_body: np.ndarray | gtsam.Rot3, b_w: np.ndarray | None = None,
                 b_a: np.ndarray | None = None, R_ig: np.ndarray | None = None,
                 P0: np.ndarray | None = None, omega_ie_enu: np.ndarray | None = None) -> None:
        layout = StateLayout(NAV_BLOCKS)
        vec = np.concatenate([np.asarray(p_enu_m, float), np.asarray(v_enu_m_s, float),
                              np.zeros(3) if b_w is None else np.asarray(b_w, float),
                              np.zeros(3) if b_a is None else np.asarray(b_a, float)])
        rots = np.stack([_rot_matrix(R_enu_body), np.eye(3) if R_ig is None else _rot_matrix(R_ig)])
        s = settings
        if P0 is None:
            P0 = np.diag(np.concatenate([
                np.full(3, s.init_pos_sigma_m), np.full(3, s.init_vel_sigma_m_s),
                [s.init_roll_pitch_sigma_rad, s.init_roll_pitch_sigma_rad, s.init_yaw_sigma_rad],
                np.full(3, s.init_gyro_bias_sigma_rad_s), np.full(3, s.init_accel_bias_sigma_m_s2),
                [s.init_imu_offset_roll_pitch_sigma_rad, s.init_imu_offset_roll_pitch_sigma_rad,
                 s.init_imu_offset_yaw_sigma_rad]]) ** 2)
        super().__init__(layout, State(layout, vec, rots), P0, s.alpha, s.beta, s.kappa)
        self.settings = s
        self.omega_ie_enu = np.zeros(3) if omega_ie_enu is None else np.asarray(omega_ie_enu, float)

    # -- accessors ---------------------------------------------------------------------------
    @property
    def p(self) -> np.ndarray:
        return self.x["p"].copy()

    @property
    def v(self) -> np.ndarray:
        return self.x["v"].copy()

    @property
    def R(self) -> np.ndarray:
        return self.x["theta"].copy()

    @property
    def pose(self) -> gtsam.Pose3:
        return pose_of(self.x)

    @property
    def has_clone(self) -> bool:
        return "clone_p" in self.layout.tangent

    def block_cov(self, a: str, b: str | None = None) -> np.ndarray:
        """Covariance block between state blocks ``a`` and ``b`` (tangent coordinates)."""
        return self.P[self.layout.tangent[a], self.layout.tangent[b or a]].copy()

    def antenna_enu(self, lever_arm_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Antenna position (3,) ENU and its covariance (3, 3): J P J^T with
        J = [I (p), -R [l]x (theta)] (right perturbation)."""
        lever = np.asarray(lever_arm_m, float)
        R = self.x["theta"]
        J = np.zeros((3, self.layout.dim))
        J[:, self.layout.tangent["p"]] = np.eye(3)
        J[:, self.layout.tangent["theta"]] = -R @ skew(lever)
        return self.x["p"] + R @ lever, _sym(J @ self.P @ J.T)

    # -- prediction ---------------------------------------------------------------------------
    def process_noise(self, dt_s: float, imu: bool = True) -> np.ndarray:
        """(dim, dim) additive tangent noise over ``dt_s`` (white-noise acceleration couples p
        and v; random walks elsewhere; clones are static)."""
        s, t = self.settings, float(dt_s)
        Q = np.zeros((self.layout.dim, self.layout.dim))
        ix = self.layout.tangent
        qa = s.accel_noise_m_s2_sqrt_hz**2 if imu else s.cv_accel_psd_m2_s3
        qg = s.gyro_noise_rad_s_sqrt_hz**2 if imu else s.cv_rot_psd_rad2_s
        I3 = np.eye(3)
        Q[ix["p"], ix["p"]] = qa * t**3 / 3 * I3
        Q[ix["p"], ix["v"]] = Q[ix["v"], ix["p"]] = qa * t**2 / 2 * I3
        Q[ix["v"], ix["v"]] = qa * t * I3
        Q[ix["theta"], ix["theta"]] = qg * t * I3
        if imu:
            Q[ix["b_w"], ix["b_w"]] = s.gyro_bias_rw_rad_s2_sqrt_hz**2 * t * I3
            Q[ix["b_a"], ix["b_a"]] = s.accel_bias_rw_m_s3_sqrt_hz**2 * t * I3
            Q[ix["theta_ig"], ix["theta_ig"]] = s.imu_offset_rw_rad_sqrt_s**2 * t * I3
        return Q

    def _kinematics(self, dts: np.ndarray, gyro: np.ndarray, acc: np.ndarray) -> Callable[[StateBatch], StateBatch]:
        g = GRAVITY_ENU_M_S2
        w_ie = self.omega_ie_enu

        def f(X: StateBatch) -> StateBatch:
            Y = StateBatch(X.layout, X.vec.copy(), X.rots.copy())
            p, v, R = X["p"].copy(), X["v"].copy(), X["theta"].copy()
            bw, ba = X["b_w"], X["b_a"]
            for dt, w, a in zip(dts, gyro, acc):
                w_b = w[None, :] - bw - np.einsum("nji,j->ni", R, w_ie)
                a_enu = np.einsum("nij,nj->ni", R, a[None, :] - ba) + g
                p = p + v * dt + 0.5 * a_enu * dt * dt
                v = v + a_enu * dt
                R = R @ so3_exp(w_b * dt)
            Y.set("p", p)
            Y.set("v", v)
            Y.set("theta", R)
            return Y

        return f

    def predict(self, dt_s: float | np.ndarray, gyro: np.ndarray, acc: np.ndarray) -> None:  # type: ignore[override]
        """IMU-driven prediction S(24)-(25) over one or several samples.

        Parameters
        ----------
        dt_s : float or (m,) seconds each sample is held (zero-order hold)
        gyro : (3,) or (m, 3) angular rate, body frame, rad/s (bias and Earth rate included)
        acc : (3,) or (m, 3) specific force, body frame, m/s^2
        """
        dts = np.atleast_1d(np.asarray(dt_s, float))
        gyro = np.atleast_2d(np.asarray(gyro, float))
        acc = np.atleast_2d(np.asarray(acc, float))
        if not (len(dts) == len(gyro) == len(acc)):
            raise ValueError("dt_s, gyro and acc must have the same number of samples")
        if dts.sum() <= 0:
            return
        super().predict(self._kinematics(dts, gyro, acc), self.process_noise(float(dts.sum()), imu=True))

    def predict_constant_velocity(self, dt_s: float) -> None:
        """No-IMU prediction: p += v dt, attitude and biases held, with process noise."""
        if dt_s <= 0:
            return

        def f(X: StateBatch) -> StateBatch:
            Y = StateBatch(X.layout, X.vec.copy(), X.rots.copy())
            Y.set("p", X["p"] + X["v"] * dt_s)
            return Y

        super().predict(f, self.process_noise(dt_s, imu=False))

    # -- stochastic cloning -------------------------------------------------------------------
    def clone_pose(self) -> None:
        """Copy (p, theta) into the state with their full cross-covariance (replacing any clone)."""
        self.marginalize([b.name for b in CLONE_BLOCKS])
        ix = self.layout.tangent
        J = np.zeros((6, self.layout.dim))
        J[0:3, ix["p"]] = np.eye(3)
        J[3:6, ix["theta"]] = np.eye(3)
        self.augment(CLONE_BLOCKS, self.x["p"].copy(), self.x["theta"][None].copy(), J)

    def drop_clone(self) -> None:
        self.marginalize([b.name for b in CLONE_BLOCKS])

    # -- measurement updates -------------------------------------------------------------------
    def update_odometry(self, T_prev_curr: gtsam.Pose3, cov6: np.ndarray,
                        pose_prev: gtsam.Pose3 | None = None) -> UpdateInfo:
        """LiDAR odometry S(26)-(27): relative body pose from the previous epoch.

        Uses the cloned previous pose (:meth:`clone_pose`) unless ``pose_prev`` is given, in
        which case that pose is held fixed (the paper's literal form; over-confident).
        ``cov6`` is in the Pose3 tangent [rot (rad), trans (m)] of the previous body frame.
        """
        T_meas = T_prev_curr
        if pose_prev is not None:
            def h(x: State) -> np.ndarray:
                return between_error(pose_prev, pose_of(x), T_meas)
        else:
            if not self.has_clone:
                raise SolverError("odometry update needs a cloned previous pose (call clone_pose)")

            def h(x: State) -> np.ndarray:
                return between_error(clone_pose_of(x), pose_of(x), T_meas)

        return self.update(h, np.zeros(6), np.asarray(cov6, float), label="odometry")

    def update_position_prior(self, p_body_enu_m: np.ndarray, cov_enu_m2: np.ndarray,
                              gate_probability: float | None = None) -> UpdateInfo:
        """City-model matching S(28): body-origin position in ENU with its ENU covariance."""
        return self.update(lambda X: X["p"], np.asarray(p_body_enu_m, float), np.asarray(cov_enu_m2, float),
                           batch=True, gate_probability=gate_probability, label="city_model")

    def update_orientation(self, R_meas: np.ndarray | gtsam.Rot3, cov3: np.ndarray,
                           gate_probability: float | None = None) -> UpdateInfo:
        """IMU orientation S(30): measured R_w_body = R_ig R_enu_body; error
        Log(R_meas^T R_ig R) in the measurement's right tangent (body frame), ``cov3`` (3, 3)."""
        Rm = _rot_matrix(R_meas)

        def h(X: StateBatch) -> np.ndarray:
            return so3_log(np.einsum("ji,njk,nkl->nil", Rm, X["theta_ig"], X["theta"]))

        return self.update(h, np.zeros(3), np.asarray(cov3, float), batch=True,
                           gate_probability=gate_probability, label="imu_orientation")

    def _update_differenced(self, epoch: GnssEpoch, T_ecef_enu: gtsam.Pose3, lever_arm_m: np.ndarray,
                            systems: Sequence[str] | None, use_sd: bool) -> UpdateInfo | None:
        """Gated update with fault exclusion: while the NIS fails the gate, drop the satellite
        with the largest standardised innovation (at most ``max_exclusions``)."""
        s = self.settings
        excluded: set[int] = set()
        while True:
            model = differenced_model(epoch, T_ecef_enu, lever_arm_m, systems, use_sd, excluded)
            if model is None:
                return None
            info = self.update(model.h, np.zeros(model.dim), model.R, gate_probability=s.gate_probability,
                               label=model.kind)
            info.n_excluded = len(excluded)
            if info.accepted or len(excluded) >= s.max_exclusions:
                return info
            z = np.abs(info.innovation) / np.sqrt(np.diag(info.S))
            _, sat = model.row_satellites()[int(np.argmax(z))]
            excluded.add(sat)

    def update_double_differences(self, epoch: GnssEpoch, frame: EnuFrame | gtsam.Pose3,
                                  lever_arm_m: np.ndarray, systems: Sequence[str] | None = None
                                  ) -> UpdateInfo | None:
        """GNSS double differences S(31) with the dense covariance S(22) (see
        :func:`differenced_model`). The base station is already in ``epoch.sd_m`` (single
        differences against its corrections). None when fewer than two SDs per constellation."""
        T = frame if isinstance(frame, gtsam.Pose3) else ecef_T_enu(frame)
        return self._update_differenced(epoch, T, lever_arm_m, systems, use_sd=True)

    def update_pseudoranges(self, epoch: GnssEpoch, frame: EnuFrame | gtsam.Pose3,
                            lever_arm_m: np.ndarray, systems: Sequence[str] | None = None
                            ) -> UpdateInfo | None:
        """Undifferenced pseudoranges with the receiver clock eliminated by between-satellite
        differences per constellation (no clock states; see the module docstring)."""
        T = frame if isinstance(frame, gtsam.Pose3) else ecef_T_enu(frame)
        return self._update_differenced(epoch, T, lever_arm_m, systems, use_sd=False)


# ---------------------------------------------------------------------------------------------
# Initialisation
# ---------------------------------------------------------------------------------------------
def earth_rate_enu(frame: EnuFrame) -> np.ndarray:
    """(3,) Earth rotation rate in the ENU frame at the frame origin, rad/s."""
    lat, _, _ = ecef_to_geodetic(frame.origin_ecef_m)
    lat = float(lat)
    return OMEGA_E_GPS_RAD_S * np.array([0.0, np.cos(lat), np.sin(lat)])


def roll_pitch_from_gravity(f_body_m_s2: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) rad of a static body from its mean specific force (3,) (body z up: a level
    IMU reads +g on z). ZYX convention, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    f = np.asarray(f_body_m_s2, float)
    return float(np.arctan2(f[1], f[2])), float(np.arctan2(-f[0], np.hypot(f[1], f[2])))


@dataclass
class _ImuStream:
    """IMU samples in GPS seconds, rotated into the body frame."""

    t_s: np.ndarray
    gyro: np.ndarray
    acc: np.ndarray
    R_w_body: np.ndarray | None  # (n, 3, 3) orientation (ENU-like AHRS frame <- body), NaN rows

    @classmethod
    def from_series(cls, imu, R_body_imu: np.ndarray) -> "_ImuStream":
        Rb = np.asarray(R_body_imu, float)
        t = unix_ns_to_gps(np.asarray(imu.stamp_ns, np.int64))
        order = np.argsort(t, kind="stable")
        t = np.asarray(t, float)[order]
        gyro = np.asarray(imu.gyro_rad_s, float)[order] @ Rb.T
        acc = np.asarray(imu.acc_m_s2, float)[order] @ Rb.T
        q = np.asarray(imu.quat_xyzw, float)[order]
        R = None
        ok = np.isfinite(q).all(axis=1) & (np.linalg.norm(q, axis=1) > 0.5)
        if ok.any():
            R = np.full((len(t), 3, 3), np.nan)
            R[ok] = Rotation.from_quat(q[ok]).as_matrix() @ Rb.T
        return cls(t, gyro, acc, R)

    def segments(self, t_a: float, t_b: float, max_hold_s: float = 0.2
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(dts, gyro, acc, stale) of the zero-order-hold segments covering (t_a, t_b]; a
        segment is ``stale`` when its sample is more than ``max_hold_s`` old (an IMU gap, or
        before the first sample): the caller predicts those without the IMU."""
        inside = self.t_s[(self.t_s > t_a) & (self.t_s < t_b)]
        edges = np.concatenate([[t_a], inside, [t_b]])
        dts = np.diff(edges)
        j = np.searchsorted(self.t_s, edges[:-1], side="right") - 1
        stale = (j < 0) | (edges[1:] - self.t_s[np.clip(j, 0, None)] > max_hold_s)
        j = np.clip(j, 0, len(self.t_s) - 1)
        keep = dts > 0
        return dts[keep], self.gyro[j[keep]], self.acc[j[keep]], stale[keep]

    def orientation_at(self, t: float, max_gap_s: float = 0.05) -> np.ndarray | None:
        if self.R_w_body is None or len(self.t_s) == 0:
            return None
        j = int(np.clip(np.searchsorted(self.t_s, t), 0, len(self.t_s) - 1))
        cands = [i for i in (j - 1, j) if 0 <= i < len(self.t_s)]
        i = min(cands, key=lambda i: abs(self.t_s[i] - t))
        if abs(self.t_s[i] - t) > max_gap_s or not np.isfinite(self.R_w_body[i]).all():
            return None
        return self.R_w_body[i]


def _chunks(dts: np.ndarray, interval_s: float) -> list[slice]:
    """Consecutive segments grouped so that each group spans about ``interval_s``."""
    if interval_s <= 0:
        return [slice(i, i + 1) for i in range(len(dts))]
    out, start, acc = [], 0, 0.0
    for i, d in enumerate(dts):
        acc += d
        if acc >= interval_s - 1e-9:
            out.append(slice(start, i + 1))
            start, acc = i + 1, 0.0
    if start < len(dts):
        out.append(slice(start, len(dts)))
    return out


# ---------------------------------------------------------------------------------------------
# The streaming run
# ---------------------------------------------------------------------------------------------
class _EpochList:
    """A plain list of epochs behaving like the fusion's NLOS gate (no NLOS handling)."""

    def __init__(self, epochs: Sequence[GnssEpoch]) -> None:
        self.base = list(epochs)

    def epoch_at(self, k: int, antenna_ecef_m: np.ndarray | None) -> GnssEpoch:
        return self.base[k]


def _receiver_clocks(ep: GnssEpoch, ant_ecef: np.ndarray, systems: Sequence[str]) -> dict[str, float]:
    """Receiver clock per constellation given the antenna (median pseudorange residual, s)."""
    out = {}
    for s in systems:
        m = (ep.system == s) & np.isfinite(ep.pr_m)
        if not m.any():
            out[s] = float("nan")
            continue
        rng, _ = geometric_range_m(ep.sat_pos_ecef_m[m], ant_ecef)
        out[s] = float(np.median(ep.pr_m[m] - rng + C_M_S * ep.sat_clk_s[m]) / C_M_S)
    return out


def _initial_filter(settings: UkfSettings, buf: list[tuple[float, np.ndarray]], ep: GnssEpoch, k: int,
                    imu: _ImuStream | None, fe, frame: EnuFrame, lever: np.ndarray,
                    omega_ie: np.ndarray) -> tuple[Ukf, dict] | None:
    """The paper's static initialisation: averaged GNSS position, gravity -> roll/pitch, mean gyro
    -> gyro bias (when static); yaw from the IMU orientation, else from the first motion
    (Doppler velocity, or the GNSS displacement) with the body-frame direction of motion from
    the odometry (default: forward). None while no heading is available yet."""
    s = settings
    t0, t1 = buf[0][0], ep.t_s
    info: dict = {"epoch": k}
    roll = pitch = 0.0
    bw = np.zeros(3)
    rp_sigma = s.init_roll_pitch_sigma_rad
    static = True
    R_meas = None
    if imu is not None and len(imu.t_s):
        m = (imu.t_s >= t0 - 1e-6) & (imu.t_s <= t1 + 1e-6)
        if m.sum() >= 2:
            f = imu.acc[m].mean(axis=0)
            static = bool(np.std(np.linalg.norm(imu.acc[m], axis=1)) < 0.3
                          and np.linalg.norm(imu.gyro[m].mean(axis=0)) < 0.05)
            roll, pitch = roll_pitch_from_gravity(f)
            if not static:
                rp_sigma = 3 * rp_sigma  # accelerations bias the gravity direction
        if s.use_imu_orientation:
            R_meas = imu.orientation_at(t1)
    else:
        rp_sigma = max(rp_sigma, 0.05)  # ground vehicle assumed near level
    pts = np.array([b[1] for b in buf])
    moved = float(np.linalg.norm(pts[-1, :2] - pts[0, :2])) if len(pts) > 1 else 0.0
    # heading
    yaw_sigma = s.init_yaw_sigma_rad
    v0 = np.zeros(3)
    vel = None
    if np.isfinite(ep.spp_ecef_m).all():
        from ..gnss.velocity import doppler_velocity

        v_ecef, _, _ = doppler_velocity(ep, ep.spp_ecef_m)
        if np.isfinite(v_ecef).all() and np.linalg.norm(v_ecef) < 100.0:
            vel = frame.R_enu_ecef @ v_ecef
    body_dir = 0.0
    rel = fe.odometry(k) if fe is not None else None
    if rel is not None and np.linalg.norm(rel.T_prev_curr.translation()[:2]) > 0.2:
        tb = rel.T_prev_curr.translation()
        body_dir = float(np.arctan2(tb[1], tb[0]))
    if R_meas is not None:
        yaw = float(gtsam.Rot3(R_meas).yaw())
        info["heading"] = "imu_orientation"
    elif vel is not None and np.hypot(vel[0], vel[1]) >= s.heading_min_speed_m_s:
        speed = float(np.hypot(vel[0], vel[1]))
        yaw = float(np.arctan2(vel[1], vel[0])) - body_dir
        yaw_sigma = float(np.clip(0.3 / speed, 0.03, 0.5))
        info["heading"] = "doppler"
        static, v0 = False, vel.copy()
    elif moved >= s.heading_init_distance_m:
        d = pts[-1] - pts[0]
        yaw = float(np.arctan2(d[1], d[0])) - body_dir
        yaw_sigma = float(np.clip(2.0 * s.init_pos_sigma_m / moved, 0.05, 0.6))
        info["heading"] = "gnss_displacement"
        static = False
        dt = t1 - buf[0][0]
        v0 = d / max(dt, 1e-3)
    else:
        return None
    R0 = gtsam.Rot3.Ypr(yaw, pitch, roll).matrix()
    if static and imu is not None and len(imu.t_s):
        m = (imu.t_s >= t0 - 1e-6) & (imu.t_s <= t1 + 1e-6)
        if m.sum() >= 2:
            bw = imu.gyro[m].mean(axis=0) - R0.T @ omega_ie
    ant = pts.mean(axis=0) if (static and moved < s.heading_init_distance_m) else pts[-1]
    p0 = ant - R0 @ lever
    R_ig = R_meas @ R0.T if R_meas is not None else np.eye(3)
    vel_sigma = s.init_vel_sigma_m_s if static else max(s.init_vel_sigma_m_s, 1.0)
    P0 = np.diag(np.concatenate([
        np.full(3, s.init_pos_sigma_m), np.full(3, vel_sigma), [rp_sigma, rp_sigma, yaw_sigma],
        np.full(3, s.init_gyro_bias_sigma_rad_s), np.full(3, s.init_accel_bias_sigma_m_s2),
        [s.init_imu_offset_roll_pitch_sigma_rad, s.init_imu_offset_roll_pitch_sigma_rad,
         s.init_imu_offset_yaw_sigma_rad]]) ** 2)
    info.update(static=static, roll=roll, pitch=pitch, yaw=yaw, n_averaged=len(pts))
    return Ukf(s, p0, v0 if not static else np.zeros(3), R0, bw, None, R_ig, P0, omega_ie), info


def run_ukf(gate, fe, imu, settings: UkfSettings, frame: EnuFrame, lever_arm_m: np.ndarray,
            systems: Sequence[str], R_body_imu: np.ndarray = np.eye(3), method: str = "ukf",
            progress: Callable[[float], None] | None = None, search_m: float = 12.0,
            lost_after: int = 5) -> TrajectoryEstimate:
    """Run the reference UKF over the epochs of ``gate`` (the same stream as
    :func:`~pgnss_graph.fusion.estimators.run_fusion_fixed_lag`).

    Per GNSS epoch k: predict with the IMU samples since the previous epoch (or constant
    velocity without IMU); LiDAR odometry against the cloned previous pose (when
    ``fe.odometry(k).k_prev`` is that epoch); city-model match ``fe.match(k, pose, search)``
    from the current estimate (used when ``pm.ok``); IMU orientation; GNSS DD (single
    differences present) or clock-eliminated pseudorange differences from
    ``gate.epoch_at(k, antenna ECEF)``. Nothing looks ahead except the static initialisation
    window at the start, whose epochs are reported unavailable.

    Parameters
    ----------
    gate : :class:`~pgnss_graph.fusion.estimators.NlosGate` (``base``, ``epoch_at``) or a list
        of :class:`GnssEpoch`
    fe : :class:`~pgnss_graph.fusion.frontend.LidarFrontEnd` or None (no LiDAR)
    imu : :class:`~pgnss_graph.datasets.rosbag_source.ImuSeries` (stamps UTC ns, IMU frame) or None
    settings : :class:`UkfSettings`;  frame : ENU frame;  lever_arm_m : (3,) antenna in the body
    systems : constellations used;  R_body_imu : (3, 3) IMU-to-body rotation
    search_m, lost_after : city-model search radius after ``lost_after`` epochs without a prior

    Returns
    -------
    TrajectoryEstimate with per-epoch latency, antenna covariance (ENU) and receiver clocks
    (from the pseudoranges at the estimate); ``info`` has update counts and NIS values.
    """
    if not hasattr(gate, "epoch_at"):
        gate = _EpochList(gate)
    n = len(gate.base)
    if n == 0:
        raise SolverError("no GNSS epochs to filter")
    s = settings
    lever = np.asarray(lever_arm_m, float)
    T_ecef_enu = ecef_T_enu(frame)
    omega_ie = earth_rate_enu(frame) if s.earth_rate else np.zeros(3)
    stream = _ImuStream.from_series(imu, R_body_imu) if imu is not None else None
    if stream is not None and len(stream.t_s) == 0:
        stream = None
    rot_cov = np.diag(np.asarray(s.orientation_sigma_rad, float) ** 2)
    t_ep = np.array([e.t_s for e in gate.base])
    poses: list[gtsam.Pose3 | None] = [None] * n
    vels = np.full((n, 3), np.nan)
    cov = np.full((n, 3, 3), np.nan)
    latency = np.full(n, np.nan)
    clocks = {sy: np.full(n, np.nan) for sy in systems}
    counts = {"odometry": 0, "city_model": 0, "imu_orientation": 0, "dd": 0, "pr_diff": 0,
              "rejected": 0, "excluded": 0, "resets": 0}
    nis: dict[str, list[float]] = {"odometry": [], "city_model": [], "imu_orientation": [], "gnss": []}
    ukf: Ukf | None = None
    buf: list[tuple[float, np.ndarray]] = []
    init_info: dict = {}
    last_k = -1
    last_prior = -10**9
    t0_run = time.perf_counter()

    def note(info: UpdateInfo | None, key: str) -> None:
        if info is None:
            return
        if info.accepted:
            counts[key] += 1
            nis["gnss" if key in ("dd", "pr_diff") else key].append(info.nis)
        else:
            counts["rejected"] += 1

    for k in range(n):
        t_start = time.perf_counter()
        ep0 = gate.base[k]
        just_started = False
        if ukf is None:
            if np.isfinite(ep0.spp_ecef_m).all():
                buf.append((ep0.t_s, frame.to_enu(ep0.spp_ecef_m)))
            if buf and ep0.t_s - buf[0][0] >= s.static_init_s - 1e-9:
                out = _initial_filter(s, buf, ep0, k, stream, fe, frame, lever, omega_ie)
                if out is not None:
                    ukf, init_info = out
                    just_started = True
            if ukf is None:
                latency[k] = time.perf_counter() - t_start
                if progress is not None:
                    progress((k + 1) / n)
                continue
        else:
            dt = ep0.t_s - t_ep[last_k]
            if stream is not None:
                dts, gyro, acc, stale = stream.segments(t_ep[last_k], ep0.t_s)
                i = 0
                while i < len(dts):  # runs of fresh IMU samples, and gaps bridged without it
                    j = i
                    while j < len(dts) and stale[j] == stale[i]:
                        j += 1
                    if stale[i]:
                        ukf.predict_constant_velocity(float(dts[i:j].sum()))
                    else:
                        for sl in _chunks(dts[i:j], s.predict_interval_s):
                            ukf.predict(dts[i:j][sl], gyro[i:j][sl], acc[i:j][sl])
                    i = j
            else:
                ukf.predict_constant_velocity(dt)
            if s.use_odometry and fe is not None:
                rel = fe.odometry(k)
                if rel is not None and rel.k_prev == last_k and ukf.has_clone:
                    note(ukf.update_odometry(rel.T_prev_curr, rel.covariance_6x6), "odometry")
        if s.use_city_model and fe is not None:
            lost = k - last_prior > lost_after
            pm = fe.match(k, ukf.pose, search_m if lost else 0.0)
            if pm is not None and pm.ok:
                info = ukf.update_position_prior(pm.p_body_enu_m, pm.cov_enu_m2,
                                                 gate_probability=None if lost else s.gate_probability)
                note(info, "city_model")
                if info.accepted:
                    last_prior = k
        if stream is not None and s.use_imu_orientation and not just_started:
            Rm = stream.orientation_at(ep0.t_s)
            if Rm is not None:
                note(ukf.update_orientation(Rm, rot_cov, s.gate_probability), "imu_orientation")
        if s.use_gnss:
            ant_enu, _ = ukf.antenna_enu(lever)
            ep = gate.epoch_at(k, None if just_started else frame.to_ecef(ant_enu))
            use_sd = ep.sd_m is not None and int(np.isfinite(ep.sd_m).sum()) >= 2
            info = (ukf.update_double_differences(ep, T_ecef_enu, lever, systems) if use_sd
                    else ukf.update_pseudoranges(ep, T_ecef_enu, lever, systems))
            if info is not None:
                counts["excluded"] += info.n_excluded
            note(info, "dd" if use_sd else "pr_diff")
        else:
            ep = gate.base[k]
        if not (np.isfinite(ukf.P).all() and np.isfinite(ukf.x.vec).all()):
            counts["resets"] += 1  # diverged: start again from the next epochs' GNSS
            ukf, buf, last_k = None, [], -1
            latency[k] = time.perf_counter() - t_start
            if progress is not None:
                progress((k + 1) / n)
            continue
        ant_enu, ant_cov = ukf.antenna_enu(lever)
        poses[k] = ukf.pose
        vels[k] = ukf.v
        cov[k] = ant_cov
        for sy, c in _receiver_clocks(ep, frame.to_ecef(ant_enu), systems).items():
            clocks[sy][k] = c
        ukf.clone_pose()
        last_k = k
        latency[k] = time.perf_counter() - t_start
        if progress is not None:
            progress((k + 1) / n)
    est = TrajectoryEstimate.from_poses(t_ep, poses, vels, clocks, frame, lever, cov, latency, method)
    est.runtime_s = time.perf_counter() - t0_run
    est.info.update(counts)
    est.info["n_priors"] = counts["city_model"]
    est.info["nis"] = {key: np.array(v) for key, v in nis.items()}
    est.info["init"] = init_info
    return est


__all__ = ["UkfSettings", "Ukf", "SigmaPointFilter", "StateLayout", "State", "StateBatch", "Block",
           "UpdateInfo", "DifferencedModel", "differenced_model", "rotation_mean", "so3_exp", "so3_log",
           "vector_layout", "pose_of", "clone_pose_of", "run_ukf", "roll_pitch_from_gravity", "earth_rate_enu",
           "GRAVITY_ENU_M_S2"]
