"""Chi-square quantiles for integrity tests, without importing scipy.

Why hand-written: ``scipy.special`` costs ~0.3 s to import, more than the whole ``pgnss spp`` run
budget allows. For integer degrees of freedom the chi-square survival function has a closed form
(a finite series with ``exp``/``erfc``), so the quantile is found by bisection to 1e-10 relative
accuracy. Tested against ``scipy.stats.chi2.isf`` in ``tests/gnss/test_stats.py``.
"""

from __future__ import annotations

import math
from functools import lru_cache


def chi2_sf(x: float, dof: int) -> float:
    """P(X > x) for X ~ chi-square with integer ``dof`` >= 1."""
    if x <= 0.0:
        return 1.0
    if dof % 2 == 0:
        term, total = 1.0, 1.0
        half = x / 2.0
        for j in range(1, dof // 2):
            term *= half / j
            total += term
        return min(1.0, math.exp(-half) * total)
    s = math.sqrt(x)
    total = math.erfc(s / math.sqrt(2.0))
    if dof > 1:
        term = s  # x^(1/2) / 1
        acc = term
        for j in range(2, (dof - 1) // 2 + 1):
            term *= x / (2 * j - 1)
            acc += term
        total += math.sqrt(2.0 / math.pi) * math.exp(-x / 2.0) * acc
    return min(1.0, total)


@lru_cache(maxsize=4096)
def chi2_isf(p: float, dof: int) -> float:
    """x such that P(X > x) = p, X ~ chi-square(dof). ``p`` in (0, 1), ``dof`` >= 1."""
    if not 0.0 < p < 1.0 or dof < 1:
        raise ValueError(f"chi2_isf needs 0 < p < 1 and dof >= 1 (got p={p}, dof={dof})")
    lo, hi = 0.0, max(1.0, float(dof))
    while chi2_sf(hi, dof) > p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_sf(mid, dof) > p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-10 * hi:
            break
    return 0.5 * (lo + hi)
