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


def snapshot_consistency(ep: GnssEpoch, probability: float, min_redundancy: int = 2,
                         iterations: int = 5) -> tuple[bool, float, int]:
    """Is the epoch's snapshot fix consistent with its own pseudoranges? (ok, q, dof).

    The least-squares fix of the epoch's pseudoranges (position and one clock per
    constellation, from ``spp_ecef_m``, weights ``1 / pr_sigma_m^2``) and the chi-square test of
    its weighted residual sum q against ``probability`` with dof = measurements - 3 - clocks;
    not consistent with fewer than ``min_redundancy`` degrees of freedom (nothing to test) or
    without a fix. A fix in a deep canyon with an NLOS signal in it fails: the 16-beam canyon's
    first twelve fixes (140-350 m off) gave q = 56-218 on 3-8 dof, the first that passed was 4 m
    off.
    """
    dof = redundancy(ep)
    if dof < max(min_redundancy, 1):
        return False, float("nan"), dof
    ok = np.isfinite(ep.pr_m) & np.isfinite(ep.pr_sigma_m) & (ep.pr_sigma_m > 0)
    systems = sorted({str(x) for x in ep.system[ok]})
    from scipy.stats import chi2

    from .geometry import range_gradient

    sats, pr, w = ep.sat_pos_ecef_m[ok], ep.pr_m[ok] + C_M_S * ep.sat_clk_s[ok], 1.0 / ep.pr_sigma_m[ok]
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
    q = float(np.sum(((pr - rng - c[col]) * w) ** 2))
    return bool(q <= chi2.ppf(probability, dof)), q, dof


__all__ = ["redundancy", "snapshot_consistency"]
