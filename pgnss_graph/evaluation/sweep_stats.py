"""Statistics of a seed sweep: means with Student-t confidence intervals and paired comparisons.

Pure maths, no I/O: the sweep runner (``pgnss_graph.sweep``) feeds it one value per seed.

A seed is one simulated city and drive, so the seeds are the independent samples: a method's
accuracy on a scenario is the mean over seeds with a t interval (the per-seed values are means
over hundreds of epochs, close to normal, and a handful of seeds is all a sweep affords, which
is what the t distribution is for). Two methods run on the same seeds are compared *paired*
(the difference per seed removes the city-to-city spread both share): the mean difference with
its t interval, the share of seeds each wins, and the Wilcoxon signed-rank test, which assumes
no normality of the differences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .metrics import common_epoch_means

#: the metrics a sweep summarises, and whether a smaller value is better
METRICS: dict[str, bool] = {"h_mean_m": True, "h_p95_m": True, "availability": False}

#: below this many non-zero differences the two-sided Wilcoxon p cannot fall below 0.05
#: (n = 5: the smallest exact p is 2 / 2**5 = 0.0625)
WILCOXON_MIN_N = 6


@dataclass(frozen=True)
class MeanCi:
    """Mean of ``n`` values with a two-sided Student-t confidence interval.

    Attributes
    ----------
    n : number of finite values used
    mean, sd : their mean and sample standard deviation (ddof 1; NaN for n < 2)
    lo, hi : the interval's bounds (NaN for n < 2: one seed says nothing of the spread)
    level : confidence level (0.95: 95 %)
    """

    n: int
    mean: float
    sd: float
    lo: float
    hi: float
    level: float = 0.95

    @property
    def half_width(self) -> float:
        return (self.hi - self.lo) / 2.0


def mean_ci(values, level: float = 0.95) -> MeanCi:
    """Mean and Student-t confidence interval ``mean +- t_{(1+level)/2, n-1} * sd / sqrt(n)``.

    Non-finite values (a seed where the method had no fix) are left out, and ``n`` says how many
    remain.
    """
    from scipy import stats

    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return MeanCi(0, math.nan, math.nan, math.nan, math.nan, level)
    m = float(x.mean())
    if n < 2:
        return MeanCi(1, m, math.nan, math.nan, math.nan, level)
    sd = float(x.std(ddof=1))
    h = float(stats.t.ppf(0.5 + level / 2.0, n - 1)) * sd / math.sqrt(n)
    return MeanCi(n, m, sd, m - h, m + h, level)


@dataclass(frozen=True)
class PairedComparison:
    """``a - b`` on the seeds both have a value for.

    Attributes
    ----------
    n : paired seeds
    diff : mean difference ``a - b`` with its t interval (a negative error difference: ``a`` better)
    won, lost, tied : seeds on which ``a`` is better than, worse than, equal to ``b``
    p_value : two-sided Wilcoxon signed-rank p (NaN when it cannot be computed: fewer than one
        non-zero difference)
    note : why the p value is weak or missing ('' when it is an ordinary test)
    """

    n: int
    diff: MeanCi
    won: int
    lost: int
    tied: int
    p_value: float
    note: str = ""

    @property
    def share_won(self) -> float:
        """Share of the paired seeds ``a`` wins (NaN without seeds)."""
        return self.won / self.n if self.n else math.nan


def paired_comparison(a, b, lower_is_better: bool = True, level: float = 0.95) -> PairedComparison:
    """Compare ``a`` and ``b`` seed by seed (arrays in the same seed order; NaN: no value).

    The Wilcoxon test drops zero differences (Wilcoxon's own rule); with fewer than
    :data:`WILCOXON_MIN_N` non-zero differences the exact p is still given but cannot reach 0.05,
    and ``note`` says so; with none at all (every seed tied) there is nothing to test and the p
    value is NaN.
    """
    from scipy import stats

    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.shape != b.shape:
        raise ValueError(f"paired values need one value per seed each, got {a.shape} and {b.shape}")
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    n = int(d.size)
    better = d < 0 if lower_is_better else d > 0
    worse = d > 0 if lower_is_better else d < 0
    won, lost = int(better.sum()), int(worse.sum())
    tied = n - won - lost
    nz = int(np.count_nonzero(d))
    if n == 0:
        return PairedComparison(0, mean_ci(d, level), 0, 0, 0, math.nan, "no paired seeds")
    if nz == 0:
        return PairedComparison(n, mean_ci(d, level), won, lost, tied, math.nan,
                                "every difference is zero: nothing to test")
    p = float(stats.wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)
    note = ""
    if nz < WILCOXON_MIN_N:
        note = (f"only {nz} non-zero difference(s): the two-sided p cannot fall below "
                f"{2.0 / 2 ** nz:.3g}")
    elif tied:
        note = f"{tied} tied seed(s) left out of the test"
    return PairedComparison(n, mean_ci(d, level), won, lost, tied, p, note)




#: the paired metric on the epochs both sides have a solution for (see ``summarise``)
COMMON = "h_mean_common_m"


def summarise(rows: list[dict], pairings: list[tuple[str, str]] = (), level: float = 0.95,
              epoch_errors: Callable[[dict], tuple[np.ndarray, np.ndarray] | None] | None = None) -> dict:
    """The sweep's statistics from its cell table.

    Parameters
    ----------
    rows : one dict per (cell, trajectory) with ``scenario``, ``variant``, ``seed``, ``trajectory``,
        ``status`` ('ok' counts) and the :data:`METRICS` (m; availability a share 0..1; None: none)
    pairings : (a, b) trajectory names compared as ``a - b`` on every (scenario, variant) that has both;
        a side ``'name [variant]'`` takes that variant's trajectory (a comparison across variants,
        e.g. ``('fgo_fixed_lag [graph.lag_s=5]', 'fgo_fixed_lag [graph.lag_s=20]')``), once per scenario
    level : confidence level
    epoch_errors : row -> (t_gps_s (n,), horizontal error (n,), NaN: no solution) of that row's
        trajectory, or None; given, each pair also compares the two on the epochs both have a
        solution for (:data:`COMMON`: per seed, each side's mean over the shared epochs)

    Returns
    -------
    dict with ``means``: per (scenario, variant, trajectory) each metric's :class:`MeanCi` fields
    across seeds and its median, and ``pairs``: per (scenario, variant, a, b) each metric's paired comparison.
    """
    groups: dict[tuple[str, str], dict[str, dict]] = {}
    for r in rows:
        if r.get("status") != "ok":
            continue
        g = groups.setdefault((str(r["scenario"]), str(r["variant"])), {})
        g.setdefault(str(r["trajectory"]), {})[r["seed"]] = r

    means, pairs = [], []
    for (sc, var), by_traj in groups.items():
        for traj, by_seed in by_traj.items():
            entry = {"scenario": sc, "variant": var, "trajectory": traj, "n_seeds": len(by_seed)}
            for m in METRICS:
                vals = np.array([_value(r, m) for r in by_seed.values()], float)
                entry[m] = _ci_dict(mean_ci(vals, level))
                # the median beside the mean: one city where a method fails moves the mean alone
                entry[m]["median"] = float(np.median(vals[np.isfinite(vals)])) if np.isfinite(vals).any() else math.nan
            means.append(entry)
        for a, b in pairings:
            (ta, va), (tb, vb) = parse_side(a), parse_side(b)
            if va is not None or vb is not None:
                continue  # across variants: below, once per scenario
            if ta in by_traj and tb in by_traj:
                pairs.append(_pair(sc, var, a, b, by_traj[ta], by_traj[tb], level, epoch_errors))
    scenarios = sorted({sc for sc, _ in groups})
    for a, b in pairings:
        (ta, va), (tb, vb) = parse_side(a), parse_side(b)
        if va is None and vb is None:
            continue
        va, vb = va or vb, vb or va  # a side without a variant takes the other's
        for sc in scenarios:
            ga, gb = groups.get((sc, va), {}), groups.get((sc, vb), {})
            if ta in ga and tb in gb:
                pairs.append(_pair(sc, f"{va} vs {vb}", a, b, ga[ta], gb[tb], level, epoch_errors))
    return {"level": level, "means": means, "pairs": pairs}


#: the scenario name of the rows :func:`pool_scenarios` adds
POOLED = "all scenarios (pooled)"


def pool_scenarios(rows: list[dict]) -> list[dict]:
    """The rows again as samples of one population (a scenario family: each city one sample).

    Returns the rows of every scenario with ``scenario`` set to :data:`POOLED` and ``seed`` to
    ``'<scenario>:<seed>'``, to be summarised beside the per-scenario rows: means and paired
    comparisons across every (scenario, seed) data set, the cities paired by themselves.
    """
    return [{**r, "scenario": POOLED, "seed": f"{r['scenario']}:{r['seed']}"} for r in rows]


def parse_side(side: str) -> tuple[str, str | None]:
    """A pairing side: ``'trajectory'`` (in each variant) or ``'trajectory [variant]'`` (that
    variant's, e.g. ``'fgo_fixed_lag [graph.lag_s=5]'``): (trajectory, variant or None)."""
    side = side.strip()
    if side.endswith("]") and "[" in side:
        name, _, var = side[:-1].partition("[")
        return name.strip(), var.strip()
    return side, None


def _pair(sc: str, var: str, a: str, b: str, by_a: dict, by_b: dict, level: float,
          epoch_errors=None) -> dict:
    """The paired comparison of two trajectories' per-seed rows (``by_a``, ``by_b``: seed -> row)."""
    seeds = sorted(set(by_a) | set(by_b), key=lambda s: (s is None, s))
    entry = {"scenario": sc, "variant": var, "a": a, "b": b}
    values = {m: ([_value(by_a.get(s), m) for s in seeds], [_value(by_b.get(s), m) for s in seeds], lower)
              for m, lower in METRICS.items()}
    if epoch_errors is not None:
        va, vb, n_common = [], [], []
        for s in seeds:
            ea = epoch_errors(by_a[s]) if s in by_a else None
            eb = epoch_errors(by_b[s]) if s in by_b else None
            ma, mb, n = common_epoch_means(ea, eb) if ea is not None and eb is not None else (math.nan, math.nan, 0)
            va.append(ma)
            vb.append(mb)
            n_common.append(n)
        if any(n_common):
            values[COMMON] = (va, vb, True)
            entry["common_epochs"] = n_common
    for m, (xa, xb, lower) in values.items():
        c = paired_comparison(xa, xb, lower, level)
        entry[m] = {"n": c.n, "diff": _ci_dict(c.diff), "won": c.won, "lost": c.lost, "tied": c.tied,
                    "share_won": c.share_won, "p_value": c.p_value, "note": c.note}
    return entry


def _value(r: dict | None, m: str) -> float:
    v = None if r is None else r.get(m)
    return math.nan if v in (None, "") else float(v)


def _ci_dict(c: MeanCi) -> dict:
    return {"n": c.n, "mean": c.mean, "sd": c.sd, "lo": c.lo, "hi": c.hi}


__all__ = ["COMMON", "METRICS", "WILCOXON_MIN_N", "MeanCi", "mean_ci", "PairedComparison", "paired_comparison",
           "summarise", "parse_side", "POOLED", "pool_scenarios"]
