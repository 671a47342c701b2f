"""Consistency of stated covariances: normalised estimation error squared (NEES) and its band.

For errors e_k ~ N(0, P_k) of dimension n, NEES_k = e_k^T P_k^-1 e_k is chi-square with n degrees
of freedom; the average of N independent values, times N, is chi-square with nN. The two-sided
95 % band of the time-average is therefore [chi2.ppf(0.025, nN) / N, chi2.ppf(0.975, nN) / N]
(Bar-Shalom, Li & Kirubarajan, ch. 5.4).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2


def nees(err: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """(N,) NEES of errors (N, n) under covariances (N, n, n), or one covariance (n, n) for all.

    Raises ValueError for shapes that do not fit together; numpy's LinAlgError for a singular
    covariance.
    """
    e = np.asarray(err, float)
    P = np.asarray(cov, float)
    if e.ndim != 2:
        raise ValueError(f"errors must be an (N, n) array, got shape {e.shape}")
    n = e.shape[1]
    if P.shape not in ((n, n), (len(e), n, n)):
        raise ValueError(f"covariances must be ({len(e)}, {n}, {n}) or ({n}, {n}) for errors of "
                         f"shape {e.shape}, got shape {P.shape}")
    return np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])


def nees_band(n_samples: int, dof: int, level: float = 0.95) -> tuple[float, float]:
    """Two-sided ``level`` band of the time-average NEES over ``n_samples`` values
    ((nan, nan) when there are none)."""
    if dof < 1 or not 0.0 < level < 1.0:
        raise ValueError(f"need dof >= 1 and 0 < level < 1, got dof={dof}, level={level}")
    if n_samples < 1:
        return float("nan"), float("nan")
    a = 0.5 * (1.0 - level)
    k = dof * n_samples
    return float(chi2.ppf(a, k) / n_samples), float(chi2.ppf(1.0 - a, k) / n_samples)


__all__ = ["nees", "nees_band"]
