"""Linearisation checks: a factor's Jacobians against central differences of its own error."""

from __future__ import annotations

import gtsam
import numpy as np


def factor_jacobians(factor: gtsam.NonlinearFactor, values: gtsam.Values) -> list[np.ndarray]:
    """Unwhitened Jacobians of ``factor`` at ``values`` (one per key, in key order)."""
    lin = factor.linearize(values)
    a, _ = lin.jacobian()
    # lin is whitened: undo with the noise model's sqrt information (Gaussian part).
    model = factor.noiseModel()
    if isinstance(model, gtsam.noiseModel.Robust):
        model = model.noise()
    r = model.R()
    a = np.linalg.solve(r, a)
    dims = [values.dim() if False else _dim(values, k) for k in factor.keys()]
    out, c = [], 0
    for d in dims:
        out.append(a[:, c:c + d])
        c += d
    return out


def _dim(values: gtsam.Values, key: int) -> int:
    v = gtsam.Values()
    _copy(values, v, key)
    return v.dim()


def _copy(src: gtsam.Values, dst: gtsam.Values, key: int) -> None:
    for getter, _n in ((src.atPose3, 6), (src.atPoint3, 3), (src.atDouble, 1)):
        try:
            dst.insert(key, getter(key))
            return
        except Exception:
            continue
    raise KeyError(key)


def numerical_factor_jacobians(factor: gtsam.NonlinearFactor, values: gtsam.Values,
                               eps: float = 1e-4) -> list[np.ndarray]:
    """Central differences of ``unwhitenedError`` along each variable's tangent space."""
    out = []
    for key in factor.keys():
        n = _dim(values, key)
        cols = []
        for j in range(n):
            d = np.zeros(n)
            d[j] = eps
            delta = gtsam.VectorValues()
            delta.insert(key, d)
            plus = values.retract(delta)
            delta2 = gtsam.VectorValues()
            delta2.insert(key, -d)
            minus = values.retract(delta2)
            cols.append((factor.unwhitenedError(plus) - factor.unwhitenedError(minus)) / (2 * eps))
        out.append(np.column_stack(cols))
    return out
