"""Nonlinear observability of the reference UKF's model by the Lie-derivative rank test (Shetty &
Gao S VI-B, S(33)-(35); Hermann & Krener 1977).

The process model S(24)-(25) is control-affine, x' = f0(x) + f1(x) w_m + f2(x) a_m, with the gyro
(w_m) and accelerometer (a_m) readings as inputs: f0 = [v, -R b_a + g, -J_r^-1 b_w, 0, 0, 0],
f1 = [0, 0, J_r^-1, 0, 0, 0], f2 = [0, R, 0, 0, 0, 0] (three columns each). The observability
matrix stacks the gradients of the measurement functions and of their Lie derivatives along these
fields, L_f h = (dh/dx) f (S(34)); the system is locally weakly observable at x when that matrix
has full column rank, and its null space is the set of state directions no measurement history
can tell apart.

Everything is numerical, and exact up to rounding. Rotations are unit quaternions (as in the
paper), so that every field and every measurement function is a *polynomial* in the state: R(q)
is quadratic, q' = q (x) (0, omega) / 2 is bilinear, and f0, f1, f2 and h have degrees <= 3, 1, 2
and 4. Each Lie derivative along a field is then a polynomial of known degree (at most 4 + 2k
for order k), and a central finite-difference stencil of that order is *exact* on it: the nested
differences have no truncation error, only rounding (about 1e-12 relative here), so symmetries
of the model show up as singular values at that level and the true ones are orders above (the
report keeps the singular values so that the gap can be checked). The Lie derivatives are taken
in the ambient coordinates (the quaternion fields keep |q| = 1) and the observability matrix is
then restricted to the tangent space of the unit quaternions with the filter's own chart,
dq = q (x) (0, dtheta) / 2 (right perturbation, body frame): so the report's coordinates are the
UKF's error state and there is no quaternion-norm direction to discount.

Measurements (names for :func:`observability`):

- ``imu``: not a measurement: the IMU-driven process model with biases and q_ig. Without it the
  model is constant velocity with constant attitude (state p, v, theta only).
- ``gnss_dd``: S(31), G (p_antenna - p_ref) with G from the line-of-sight differences to a
  reference satellite (six satellites, generic directions) and the antenna lever arm.
- ``odometry``: S(26)-(27). With ``odometry_model='clone'`` (the filter's stochastic cloning)
  the previous pose (p_c, R_c) is part of the state, with zero dynamics, and the measurement is
  R_c^T (p - p_c) and R_c^T R. With ``'fixed_previous'`` the previous pose is a known constant
  (the paper's literal form) -- that makes absolute position and yaw *look* observable without
  GNSS, which is the paper's statement at the end of S VI-B and an artefact of ignoring that the
  previous estimate is itself unknown.
- ``city_model``: S(28), position p.  ``city_model_orientation``: S(29), attitude R.
- ``imu_orientation``: S(30), R_ig R (needs ``imu``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from .ukf import GRAVITY_ENU_M_S2, so3_exp

MEASUREMENTS = frozenset({"imu", "gnss_dd", "odometry", "city_model", "city_model_orientation",
                          "imu_orientation"})

_AXES = ("x", "y", "z")
_ENU = ("e", "n", "u")


@dataclass
class ObservabilityReport:
    """Result of the rank test.

    Attributes
    ----------
    measurements : the measurement set analysed;  odometry_model : 'clone' or 'fixed_previous'
    state_names : (dim,) component names, e.g. 'p_e', 'theta_z' (rotation components are in the
        body frame: right perturbations);  blocks : block name -> slice
    dim, rank : state dimension and rank of the observability matrix
    singular_values : (dim,) of the row-normalised observability matrix (descending, relative to
        the largest)
    null_space : (dim, dim - rank) orthonormal basis of the unobservable directions
    block_deficiency : block -> number of independent unobservable combinations of that block
        (the rank of the null space restricted to it; 0 = the block is observable)
    named_directions : recognised unobservable directions (global translation along each ENU
        axis, global rotation about the vertical 'yaw', the IMU-orientation offset q_ig alone
        'imu_offset_x/y/z') -> True when in the null space
    unexplained : null-space dimensions the named directions do not account for
    """

    measurements: frozenset[str]
    odometry_model: str
    state_names: list[str]
    blocks: dict[str, slice]
    dim: int
    rank: int
    singular_values: np.ndarray
    null_space: np.ndarray
    block_deficiency: dict[str, int]
    named_directions: dict[str, bool]
    unexplained: int
    n_rows: int = 0
    info: dict = field(default_factory=dict)

    @property
    def fully_observable(self) -> bool:
        return self.rank == self.dim

    @property
    def unobservable_blocks(self) -> list[str]:
        return [b for b, d in self.block_deficiency.items() if d > 0]

    @property
    def unobservable_named(self) -> list[str]:
        return [n for n, v in self.named_directions.items() if v]

    def summary(self) -> str:
        m = "+".join(sorted(self.measurements))
        if self.fully_observable:
            return f"{m}: rank {self.rank}/{self.dim}, fully observable"
        blocks = ", ".join(f"{b} ({d})" for b, d in self.block_deficiency.items() if d)
        named = ", ".join(self.unobservable_named) or "none recognised"
        return (f"{m}: rank {self.rank}/{self.dim}; unobservable: {named}"
                f"{f' + {self.unexplained} other' if self.unexplained else ''}; blocks: {blocks}")


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products (N, 4) x (N, 4) or (4,), scalar first (w, x, y, z)."""
    a, b = np.broadcast_arrays(a, b)
    w1, x1, y1, z1 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    w2, x2, y2, z2 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def _qrot(q: np.ndarray) -> np.ndarray:
    """(N, 4) -> (N, 3, 3) the homogeneous quadratic R(q) (= |q|^2 times the rotation)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = ww + xx - yy - zz, 2 * (xy - wz), 2 * (xz + wy)
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = 2 * (xy + wz), ww - xx + yy - zz, 2 * (yz - wx)
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = 2 * (xz - wy), 2 * (yz + wx), ww - xx - yy + zz
    return R


def _quat_of(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def _pure(v: np.ndarray) -> np.ndarray:
    return np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)


_ROT_BLOCKS = ("theta", "theta_ig", "clone_theta")


class _Model:
    """State layouts (ambient with quaternions, tangent with rotation vectors), vector fields and
    measurement functions, all polynomial in the ambient state."""

    def __init__(self, measurements: frozenset[str], odometry_model: str, rng: np.random.Generator) -> None:
        self.imu = "imu" in measurements
        self.clone = "odometry" in measurements and odometry_model == "clone"
        blocks = ["p", "v", "theta"]
        if self.imu:
            blocks += ["b_w", "b_a", "theta_ig"]
        if self.clone:
            blocks += ["clone_p", "clone_theta"]
        self.amb: dict[str, slice] = {}
        self.blocks: dict[str, slice] = {}
        names: list[str] = []
        i = j = 0
        for b in blocks:
            na = 4 if b in _ROT_BLOCKS else 3
            self.amb[b] = slice(i, i + na)
            self.blocks[b] = slice(j, j + 3)
            names += [f"{b}_{a}" for a in (_ENU if b in ("p", "v", "clone_p") else _AXES)]
            i += na
            j += 3
        self.n_amb, self.dim, self.names = i, j, names
        # a generic point
        R = {"theta": so3_exp(rng.normal(0.0, 1.0, 3))}
        R["theta_ig"] = so3_exp(rng.normal(0.0, 0.1, 3))
        R["clone_theta"] = R["theta"] @ so3_exp(rng.normal(0.0, 0.2, 3))
        self.R0 = R
        self.R_hat = R["theta"] @ so3_exp(rng.normal(0.0, 0.2, 3))  # 'fixed_previous' pose
        self.p_hat = rng.normal(0.0, 2.0, 3)
        self.lever = np.array([0.3, -0.2, 1.2])
        u = np.array([[np.sin(a) * np.cos(e), np.cos(a) * np.cos(e), np.sin(e)]
                      for a, e in rng.uniform([0, 0.3], [2 * np.pi, 1.4], (6, 2))])
        self.G = u[1:] - u[0]  # DD geometry S(18): differences of unit vectors to the reference
        x0 = np.zeros(self.n_amb)
        x0[self.amb["p"]] = rng.normal(0.0, 2.0, 3)
        x0[self.amb["v"]] = rng.normal(0.0, 2.0, 3)
        for b in blocks:
            if b in _ROT_BLOCKS:
                x0[self.amb[b]] = _quat_of(R[b])
        if self.imu:
            x0[self.amb["b_w"]] = rng.normal(0.0, 0.05, 3)
            x0[self.amb["b_a"]] = rng.normal(0.0, 0.2, 3)
        if self.clone:
            x0[self.amb["clone_p"]] = x0[self.amb["p"]] - rng.normal(0.0, 1.0, 3)
        self.x0 = x0
        # tangent -> ambient at x0: dq = q (x) (0, dtheta) / 2 for rotations, identity otherwise
        T = np.zeros((self.n_amb, self.dim))
        for b in blocks:
            if b in _ROT_BLOCKS:
                q = x0[self.amb[b]]
                for k in range(3):
                    T[self.amb[b], self.blocks[b].start + k] = 0.5 * _qmul(q, _pure(np.eye(3)[k]))
            else:
                T[self.amb[b], self.blocks[b]] = np.eye(3)
        self.T = T
        self._cache_x: np.ndarray | None = None
        self._cache: dict[str, np.ndarray] = {}

    def get(self, X: np.ndarray, b: str) -> np.ndarray:
        return X[:, self.amb[b]]

    def rot(self, X: np.ndarray, b: str) -> np.ndarray:
        # every measurement function of one batch needs the same matrices: compute them once
        if self._cache_x is not X:
            self._cache_x, self._cache = X, {}
        if b not in self._cache:
            self._cache[b] = _qrot(self.get(X, b))
        return self._cache[b]

    # -- fields ----------------------------------------------------------------------------
    def fields(self) -> list[tuple[str, Callable[[np.ndarray], np.ndarray], int]]:
        """(name, field, polynomial degree)."""
        def f0(X: np.ndarray) -> np.ndarray:
            F = np.zeros_like(X)
            F[:, self.amb["p"]] = self.get(X, "v")
            if self.imu:
                # v' = -R b_a + g, q' = q (x) (0, -b_w) / 2: the input-free part of S(24)
                F[:, self.amb["v"]] = -np.einsum("nij,nj->ni", self.rot(X, "theta"), self.get(X, "b_a")) \
                    + GRAVITY_ENU_M_S2
                F[:, self.amb["theta"]] = -0.5 * _qmul(self.get(X, "theta"), _pure(self.get(X, "b_w")))
            return F

        out = [("f0", f0, 3 if self.imu else 1)]
        if not self.imu:
            return out
        for j in range(3):
            e = np.eye(3)[j]

            def f1(X: np.ndarray, e: np.ndarray = e) -> np.ndarray:
                F = np.zeros_like(X)
                F[:, self.amb["theta"]] = 0.5 * _qmul(self.get(X, "theta"), _pure(e))
                return F

            def f2(X: np.ndarray, e: np.ndarray = e) -> np.ndarray:
                F = np.zeros_like(X)
                F[:, self.amb["v"]] = self.rot(X, "theta") @ e
                return F

            out += [(f"f1_{_AXES[j]}", f1, 1), (f"f2_{_AXES[j]}", f2, 2)]
        return out

    # -- measurements ----------------------------------------------------------------------
    def measurement_functions(self, measurements: frozenset[str], odometry_model: str
                              ) -> list[tuple[str, Callable[[np.ndarray], np.ndarray], int]]:
        """(name, function (N, n_amb) -> (N, m), polynomial degree)."""
        out: list[tuple[str, Callable[[np.ndarray], np.ndarray], int]] = []

        def flat(M: np.ndarray) -> np.ndarray:
            return M.reshape(M.shape[0], -1)

        if "gnss_dd" in measurements:
            out.append(("gnss_dd", lambda X: (self.get(X, "p") + self.rot(X, "theta") @ self.lever) @ self.G.T, 2))
        if "odometry" in measurements:
            if odometry_model == "clone":
                def h1(X: np.ndarray) -> np.ndarray:
                    return np.einsum("nji,nj->ni", self.rot(X, "clone_theta"),
                                     self.get(X, "p") - self.get(X, "clone_p"))

                def h2(X: np.ndarray) -> np.ndarray:
                    return flat(np.einsum("nji,njk->nik", self.rot(X, "clone_theta"), self.rot(X, "theta")))
            else:
                def h1(X: np.ndarray) -> np.ndarray:
                    return np.einsum("nji,nj->ni", self.rot(X, "theta"), self.get(X, "p") - self.p_hat)

                def h2(X: np.ndarray) -> np.ndarray:
                    return flat(self.R_hat.T @ self.rot(X, "theta"))
            out += [("odometry_translation", h1, 3), ("odometry_rotation", h2, 4)]
        if "city_model" in measurements:
            out.append(("city_model", lambda X: self.get(X, "p").copy(), 1))
        if "city_model_orientation" in measurements:
            out.append(("city_model_orientation", lambda X: flat(self.rot(X, "theta")), 2))
        if "imu_orientation" in measurements:
            out.append(("imu_orientation", lambda X: flat(self.rot(X, "theta_ig") @ self.rot(X, "theta")), 4))
        return out

    # -- named symmetry directions (tangent coordinates) ---------------------------------------
    def named_directions(self) -> dict[str, np.ndarray]:
        x, b, a = self.x0, self.blocks, self.amb
        out = {}
        for j, ax in enumerate(_ENU):
            d = np.zeros(self.dim)
            d[b["p"]] = np.eye(3)[j]
            if self.clone:
                d[b["clone_p"]] = np.eye(3)[j]
            out[f"translation_{ax}"] = d
        ez = np.array([0.0, 0.0, 1.0])
        d = np.zeros(self.dim)
        d[b["p"]] = np.cross(ez, x[a["p"]])
        d[b["v"]] = np.cross(ez, x[a["v"]])
        d[b["theta"]] = self.R0["theta"].T @ ez  # Rz(e) R = R Exp(e R^T z)
        if self.imu:
            d[b["theta_ig"]] = -ez  # R_ig Rz(-e) keeps R_ig R unchanged
        if self.clone:
            d[b["clone_p"]] = np.cross(ez, x[a["clone_p"]])
            d[b["clone_theta"]] = self.R0["clone_theta"].T @ ez
        out["yaw"] = d
        if self.imu:
            for j, ax in enumerate(_AXES):
                d = np.zeros(self.dim)
                d[b["theta_ig"]] = np.eye(3)[j]
                out[f"imu_offset_{ax}"] = d  # q_ig alone: only the IMU orientation sees it
        return out


def _stencil(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Central first-derivative stencil exact for polynomials of degree <= ``order`` (rounded up
    to even): offsets (2m,) and weights (2m,)."""
    m = max(1, (order + 1) // 2)
    c = np.concatenate([np.arange(1, m + 1), -np.arange(1, m + 1)]).astype(float)
    V = np.vander(c, 2 * m, increasing=True).T  # rows: sum_i w_i c_i^k = [k == 1]
    rhs = np.zeros(2 * m)
    rhs[1] = 1.0
    return c, np.linalg.solve(V, rhs)


def _lie(h: Callable[[np.ndarray], np.ndarray], seq: tuple, degs: tuple, X: np.ndarray,
         step: float) -> np.ndarray:
    """L_{f_k} ... L_{f_1} h at the points X (N, n) -> (N, m), seq = (f_1, ..., f_k), degs the
    polynomial degrees of L_{f_{j-1}}...h for j = 1..k (each stencil exact for its level)."""
    if not seq:
        return h(X)
    F = seq[-1](X)
    c, w = _stencil(degs[-1])
    norm = np.linalg.norm(F, axis=1, keepdims=True)
    s = step / np.maximum(norm, 1.0)
    pts = np.concatenate([X + ci * s * F for ci in c])
    vals = _lie(h, seq[:-1], degs[:-1], pts, step).reshape(len(c), X.shape[0], -1)
    return np.einsum("k,knm->nm", w, vals) / s


def _gradient(h: Callable[[np.ndarray], np.ndarray], seq: tuple, degs: tuple, deg_out: int,
              x: np.ndarray, step: float) -> np.ndarray:
    """(m, n) gradient of L_seq h at x (exact stencil for the degree ``deg_out`` of L_seq h)."""
    n = x.size
    c, w = _stencil(deg_out)
    pts = np.concatenate([x + ci * step * np.eye(n) for ci in c])
    vals = _lie(h, seq, degs, pts, step).reshape(len(c), n, -1)
    return (np.einsum("k,knm->nm", w, vals) / step).T


def _sequences(fields: list, max_order: int) -> list[tuple]:
    """Field sequences (f_1, ..., f_k) for L_{f_k} ... L_{f_1} h: every sequence up to order 2
    (as S(35)); beyond, the drift k - 1 times followed by any one field (the full set grows as
    7^k, and these are the rows that bring in what order 2 lacks: the rotation of the
    gravity-and-bias term)."""
    out = []
    for k in range(max_order + 1):
        for seq in itertools.product(fields, repeat=k):
            if k <= 2 or all(name == "f0" for name, _, _ in seq[:-1]):
                out.append(seq)
    return out


def observability(measurements: Iterable[str], odometry_model: str = "clone", max_order: int = 3,
                  seed: int = 0, rank_tol: float = 1e-6, step: float = 1.0) -> ObservabilityReport:
    """Lie-derivative observability rank test of the UKF model with a set of measurements.

    Parameters
    ----------
    measurements : names from :data:`MEASUREMENTS` (see the module docstring)
    odometry_model : 'clone' (previous pose in the state, as the filter does) or
        'fixed_previous' (the paper's S(26)-(27) with the previous estimate known)
    max_order : highest Lie-derivative order. S(35) stops at 2 (L^2_{f0 f0} h1); order 3 is
        what separates the accelerometer bias from the tilt without GNSS: at order 2 the
        odometry sees only b_a - R^T g, and the rotation (an input field after two drift steps)
        tells them apart (see :func:`_sequences` for the sequences used beyond order 2)
    seed : the generic evaluation point (state and chart origins)
    rank_tol : singular values below rank_tol (relative to the largest) count as zero
    step : finite-difference step (state units; along a field, divided by the field's size when
        above one). The stencils are exact, so the step only trades rounding against the size
        of the numbers

    Returns
    -------
    ObservabilityReport
    """
    ms = frozenset(measurements)
    unknown = ms - MEASUREMENTS
    if unknown:
        raise ValueError(f"unknown measurements {sorted(unknown)}; known: {sorted(MEASUREMENTS)}")
    if "imu_orientation" in ms and "imu" not in ms:
        raise ValueError("imu_orientation needs the imu (its offset q_ig is an IMU state)")
    if odometry_model not in ("clone", "fixed_previous"):
        raise ValueError(f"odometry_model must be 'clone' or 'fixed_previous', got {odometry_model!r}")
    model = _Model(ms, odometry_model, np.random.default_rng(seed))
    hs = model.measurement_functions(ms, odometry_model)
    fields = model.fields()
    O = np.zeros((0, model.dim))
    if hs:
        # all measurement functions in one pass (one batch per field sequence)
        def h_all(X: np.ndarray) -> np.ndarray:
            return np.concatenate([h(X) for _, h, _ in hs], axis=1)

        dh = max(d for _, _, d in hs)
        rows = []
        for seq in _sequences(fields, max_order):
            degs, d = [], dh
            for _, _, df in seq:  # L_f raises the degree by deg(f) - 1
                degs.append(d)
                d = d + df - 1
            g = _gradient(h_all, tuple(f for _, f, _ in seq), tuple(degs), d, model.x0, step)
            rows.append(g @ model.T)
        O = np.vstack(rows)
    # Rows that are zero in exact arithmetic come out at the rounding level (~1e-13); normalising
    # those would turn rounding into information, so they are dropped first.
    nrm = np.linalg.norm(O, axis=1)
    O = O[nrm > 1e-9 * max(nrm.max(initial=0.0), 1e-300)]
    O = O / np.linalg.norm(O, axis=1, keepdims=True) if len(O) else O
    if len(O):
        _, sv, vt = np.linalg.svd(O, full_matrices=len(O) < model.dim)
        sv = np.concatenate([sv, np.zeros(model.dim - sv.size)]) if sv.size < model.dim else sv
        rel = sv / sv[0]
        rank = int(np.sum(rel > rank_tol))
    else:
        vt, rel, rank = np.eye(model.dim), np.zeros(model.dim), 0
    N = vt[rank:].T
    deficiency = {}
    for b, sl in model.blocks.items():
        nb = N[sl]
        deficiency[b] = int(np.sum(np.linalg.svd(nb, compute_uv=False) > 1e-4)) if nb.size else 0
    named, span = {}, []
    for name, d in model.named_directions().items():
        d = d / np.linalg.norm(d)
        res = d - N @ (N.T @ d) if N.size else d
        named[name] = bool(np.linalg.norm(res) < 1e-4)
        if named[name]:
            span.append(d)
    explained = int(np.linalg.matrix_rank(np.array(span), tol=1e-6)) if span else 0
    return ObservabilityReport(ms, odometry_model, model.names, dict(model.blocks), model.dim, rank, rel, N,
                               deficiency, named, N.shape[1] - explained, int(len(O)),
                               {"fields": [n for n, _, _ in fields], "measurement_functions":
                                [n for n, _, _ in hs], "max_order": max_order})


__all__ = ["observability", "ObservabilityReport", "MEASUREMENTS"]
