"""The error-state unscented transform on a manifold state of vector and SO(3) blocks."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Literal, Sequence

import numpy as np

from .so3 import rotation_mean, so3_exp, so3_log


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
        #: (dim, dim_mark) tangent map from the state at :meth:`mark` to the current one, or None
        self.transition: np.ndarray | None = None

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

    def mark(self) -> None:
        """Start tracking :attr:`transition`: the map F with (tangent error now) ~ F (tangent
        error at the mark) + noise, as a Rauch-Tung-Striebel smoother needs it between a posterior
        and the next prediction. Predictions compose their statistical linearisation,
        :meth:`augment` and :meth:`marginalize` their exact maps; an update ends the tracking (the
        map would no longer be a prediction's)."""
        self.transition = np.eye(self.layout.dim)

    def predict(self, f: Callable[[StateBatch], StateBatch], Q: np.ndarray) -> None:
        """Propagate sigma points through ``f`` (batched: StateBatch -> StateBatch) and add the
        tangent process noise ``Q`` (dim, dim)."""
        wm, wc, _ = self.weights()
        D, X = self.sigma_points()
        Y = f(X)
        mean = self.layout.mean(Y, wm, Y[0])
        dY = self.layout.local(Y, mean)
        if self.transition is not None:
            self.transition = _statistical_linearisation(D, dY) @ self.transition
        self.x = mean
        self.P = sym(dY.T @ (wc[:, None] * dY) + Q)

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
        S = sym(dZ.T @ (wc[:, None] * dZ) + np.asarray(R, float))
        Pxz = D.T @ (wc[:, None] * dZ)
        nu = np.atleast_1d(res(z, zhat))
        try:
            nis = float(nu @ np.linalg.solve(S, nu))
        except np.linalg.LinAlgError:
            return UpdateInfo(zhat, nu, S, float("inf"), False, label)
        if not np.isfinite(nis):  # a non-finite measurement or prediction: never applied
            return UpdateInfo(zhat, nu, S, float("inf"), False, label)
        if gate_probability is not None:
            from scipy.stats import chi2

            if nis > chi2.ppf(gate_probability, nu.size):
                return UpdateInfo(zhat, nu, S, nis, False, label)
        K = np.linalg.solve(S, Pxz.T).T
        self.transition = None
        self.x = self.layout.retract(self.x, K @ nu)[0]
        self.P = sym(self.P - K @ S @ K.T)
        return UpdateInfo(zhat, nu, S, nis, True, label)

    # -- state augmentation ------------------------------------------------------------------
    def augment(self, blocks: Sequence[Block], vec: np.ndarray, rots: np.ndarray, J: np.ndarray) -> None:
        """Append blocks whose tangent error is J @ (current tangent error): P grows by
        [[P, P J^T], [J P, J P J^T]] (stochastic cloning when J selects existing blocks)."""
        new = self.layout.with_blocks(blocks)
        x = State(new, np.concatenate([self.x.vec, np.asarray(vec, float).ravel()]),
                  np.concatenate([self.x.rots, np.asarray(rots, float).reshape(-1, 3, 3)]))
        PJ = self.P @ J.T
        self.P = sym(np.block([[self.P, PJ], [PJ.T, J @ PJ]]))
        if self.transition is not None:
            self.transition = np.vstack([self.transition, J @ self.transition])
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
        if self.transition is not None:
            self.transition = self.transition[keep]
        self.layout, self.x = new, State(new, vec, rots)


def _statistical_linearisation(D: np.ndarray, dY: np.ndarray) -> np.ndarray:
    """F (m, n) of one unscented prediction: Cov(x, y) = P F^T, from the sigma offsets D
    (2n+1, n) = [0; L^T; -L^T] (L L^T = (n + lambda) P) and the propagated points' offsets dY
    (2n+1, m). With the transform's weights, Cov(x, y) = L B / (n + lambda) for
    B = (dY_+ - dY_-) / 2 (rows: sigma directions), so F L = B^T: F is the central difference of
    the propagation along each sigma direction. Directions of zero variance (a clone the instant
    it is made duplicates its source) are left out (least squares)."""
    n = D.shape[1]
    B = 0.5 * (dY[1:n + 1] - dY[n + 1:])
    return np.linalg.lstsq(D[1:n + 1], B, rcond=1e-12)[0].T


def sym(a: np.ndarray) -> np.ndarray:
    return 0.5 * (a + a.T)
