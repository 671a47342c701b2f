"""Is a snapshot fix consistent with its own pseudoranges? The redundancy of an epoch and the
chi-square test the navigators use at start-up: the UKF averages only consistent fixes into its
first state; the graph searches the city model only from an epoch with a redundant signal
(``navigator.search_min_redundancy``) and, where configured, one that passes the test
(``navigator.search_consistency_probability``). A deep canyon's first fixes can be hundreds of
metres off with every signal used; without redundancy nothing can be tested, so such an epoch
never passes."""

from __future__ import annotations

import numpy as np

from .constants import C_M_S
from .epochs import GnssEpoch
from .geometry import geometric_range_m


def redundancy(ep: GnssEpoch) -> int:
    """Measurements of the epoch beyond the unknowns of its fix (3 + one clock per constellation;
    negative when there are too few); 0 without a snapshot fix."""
    if not np.isfinite(ep.spp_ecef_m).all() or ep.n == 0:
        return 0
    ok = np.isfinite(ep.pr_m) & np.isfinite(ep.pr_sigma_m) & (ep.pr_sigma_m > 0)
    return int(ok.sum()) - 3 - len({str(x) for x in ep.system[ok]})


def snapshot_residuals(ep: GnssEpoch, iterations: int = 5) -> tuple[np.ndarray, int]:
    """Normalised post-fit residuals of the epoch's least-squares fix: ((m,), dof).

    The fix solves position and one clock per constellation from ``spp_ecef_m`` with weights
    ``1 / pr_sigma_m^2`` on the pseudoranges. The residuals are (measured - fitted) / sigma of
    the measurements used; their sum of squares is chi-square with dof = m - 3 - clocks when
    the sigmas are right. Empty with dof <= 0 or without a fix.
    """
    y, sig = ep.pr_m, ep.pr_sigma_m
    ok = np.isfinite(y) & np.isfinite(sig) & (sig > 0)
    if not np.isfinite(ep.spp_ecef_m).all() or ok.sum() == 0:
        return np.zeros(0), 0
    systems = sorted({str(x) for x in ep.system[ok]})
    dof = int(ok.sum()) - 3 - len(systems)
    if dof <= 0:
        return np.zeros(0), dof
    from .geometry import range_gradient

    sats, pr, w = ep.sat_pos_ecef_m[ok], y[ok] + C_M_S * ep.sat_clk_s[ok], 1.0 / sig[ok]
    col = np.array([systems.index(str(x)) for x in ep.system[ok]])
    x = np.asarray(ep.spp_ecef_m, float).copy()
    rng, _ = geometric_range_m(sats, x)
    c = np.array([np.median((pr - rng)[col == j]) for j in range(len(systems))])
    for _ in range(iterations):
        rng, los = geometric_range_m(sats, x)
        r = pr - rng - c[col]
        H = np.zeros((len(pr), 3 + len(systems)))
        H[:, :3] = range_gradient(sats, los)
        H[np.arange(len(pr)), 3 + col] = 1.0
        dx = np.linalg.lstsq(H * w[:, None], r * w, rcond=None)[0]
        x, c = x + dx[:3], c + dx[3:]
        if np.linalg.norm(dx[:3]) < 1e-4:
            break
    rng, _ = geometric_range_m(sats, x)
    return (pr - rng - c[col]) * w, dof


def residuals_at(ep: GnssEpoch, antenna_ecef_m: np.ndarray, single_differences: bool = False,
                 singletons: bool = False, unbiased: bool = False) -> np.ndarray:
    """(m,) normalised clock-free residuals of the epoch's signals at a given antenna position.

    Pseudoranges (or, with ``single_differences`` and a base, single differences) minus the
    ranges from ``antenna_ecef_m`` (ECEF metres), each constellation's median taken off (its
    receiver clock), over their sigmas. No fit: at a position the epoch did not make (a
    prediction), one signal's error stays in its own residual. A constellation's only signal
    is left out (its clock takes it), or with ``singletons`` kept as a zero. ``unbiased``: a
    constellation's n residuals times sqrt(n / (n - 1)), the variance its clock took, and for
    odd n without the median signal's own (a zero), so that their squares estimate the sigmas'
    scale squared. Empty without a position.
    """
    sd = single_differences and ep.sd_m is not None and ep.sd_sigma_m is not None
    y, sig = (ep.sd_m, ep.sd_sigma_m) if sd else (ep.pr_m, ep.pr_sigma_m)
    ok = np.isfinite(y) & np.isfinite(sig) & (sig > 0)
    a = np.asarray(antenna_ecef_m, float)
    if not ok.any() or a.shape != (3,) or not np.isfinite(a).all():
        return np.zeros(0)
    rng, _ = geometric_range_m(ep.sat_pos_ecef_m[ok], a)
    r = y[ok] - rng + C_M_S * ep.sat_clk_s[ok]
    sy = ep.system[ok]
    keep = np.zeros(r.size, bool)
    for s in np.unique(sy):
        m = sy == s
        r[m] -= np.median(r[m])
        n = int(m.sum())
        if n >= 2 and unbiased:
            r[m] *= np.sqrt(n / (n - 1))
            if n % 2:  # the median signal's own residual is exactly zero: no information
                idx = np.flatnonzero(m)
                m = m.copy()
                m[idx[np.argmin(np.abs(r[idx]))]] = False
        keep |= m if (singletons or n >= 2) else False
    return (r / sig[ok])[keep]


def snapshot_consistency(ep: GnssEpoch, probability: float, min_redundancy: int = 2,
                         iterations: int = 5) -> tuple[bool, float, int]:
    """Is the epoch's snapshot fix consistent with its own pseudoranges? (ok, q, dof).

    The chi-square test of the weighted residual sum q of :func:`snapshot_residuals` (the
    pseudoranges) against ``probability`` with dof = measurements - 3 - clocks; not consistent
    with fewer than ``min_redundancy`` degrees of freedom (nothing to test) or without a fix. A
    fix in a deep canyon with an NLOS signal in it fails: the 16-beam canyon's first twelve fixes
    (140-350 m off) gave q = 56-218 on 3-8 dof, the first that passed was 4 m off.
    """
    dof = redundancy(ep)
    if dof < max(min_redundancy, 1):
        return False, float("nan"), dof
    from scipy.stats import chi2

    z, _ = snapshot_residuals(ep, iterations)
    q = float(np.sum(z ** 2))
    return bool(q <= chi2.ppf(probability, dof)), q, dof


__all__ = ["redundancy", "residuals_at", "snapshot_consistency", "snapshot_residuals"]
