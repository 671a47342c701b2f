"""Sweep statistics against independent computations: the t interval by hand, the Wilcoxon
signed-rank p by enumerating every sign pattern."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from pgnss_graph.evaluation.sweep_stats import mean_ci, paired_comparison


def test_mean_ci_matches_the_hand_formula_and_scipy():
    x = [1.2, 0.9, 1.5, 1.1, 0.7, 1.3, 1.0, 1.4]
    ci = mean_ci(x)
    n = len(x)
    m = sum(x) / n
    sd = math.sqrt(sum((v - m) ** 2 for v in x) / (n - 1))
    t975_7 = 2.3646242510102993  # Student t, 7 degrees of freedom, 97.5 % quantile (tables: 2.365)
    assert ci.n == n and ci.mean == pytest.approx(m) and ci.sd == pytest.approx(sd)
    assert ci.lo == pytest.approx(m - t975_7 * sd / math.sqrt(n))
    assert ci.hi == pytest.approx(m + t975_7 * sd / math.sqrt(n))
    lo, hi = stats.t.interval(0.95, n - 1, loc=m, scale=stats.sem(x))
    assert (ci.lo, ci.hi) == pytest.approx((lo, hi))
    assert ci.half_width == pytest.approx((hi - lo) / 2)


def test_mean_ci_leaves_out_missing_seeds_and_says_nothing_of_one_seed():
    ci = mean_ci([2.0, float("nan"), 4.0])
    assert ci.n == 2 and ci.mean == 3.0
    assert ci.hi - ci.lo == pytest.approx(2 * 12.706204736174698 * math.sqrt(2) / math.sqrt(2))
    one = mean_ci([5.0])
    assert one.n == 1 and one.mean == 5.0 and math.isnan(one.lo) and math.isnan(one.hi)
    assert mean_ci([]).n == 0 and math.isnan(mean_ci([]).mean)


def exact_wilcoxon_p(d) -> float:
    """Two-sided exact signed-rank p by enumerating the 2**n sign patterns (no ties, no zeros)."""
    d = np.asarray(d, float)
    ranks = stats.rankdata(np.abs(d))
    w = ranks[d > 0].sum()
    n = d.size
    mean = n * (n + 1) / 4
    sums = [sum(r for r, s in zip(ranks, signs) if s) for signs in itertools.product((0, 1), repeat=n)]
    dev = abs(w - mean)
    return sum(abs(s - mean) >= dev - 1e-9 for s in sums) / len(sums)


def test_wilcoxon_against_enumeration():
    a = np.array([1.10, 0.95, 1.32, 0.88, 1.05, 0.99, 1.21, 0.91])
    b = np.array([1.30, 1.00, 1.29, 1.12, 1.40, 1.18, 1.33, 0.90])
    c = paired_comparison(a, b)
    d = a - b
    assert c.n == 8 and c.won == 6 and c.lost == 2 and c.tied == 0
    assert c.share_won == 0.75
    assert c.p_value == pytest.approx(exact_wilcoxon_p(d))
    assert c.diff.mean == pytest.approx(d.mean())
    assert c.note == ""


def test_a_known_small_case():
    # 6 seeds, a better on all but the smallest difference: W- = 1, exact two-sided p = 2 * 2 / 64
    d = np.array([1.0, -2.0, -3.0, -4.0, -5.0, -6.0])
    c = paired_comparison(d, np.zeros(6))
    assert c.p_value == pytest.approx(4 / 64)
    assert c.won == 5 and c.lost == 1


def test_fewer_than_six_seeds_are_flagged_honestly():
    c = paired_comparison([1.0, 2.0, 3.0, 4.0, 5.0], [2.0, 4.0, 6.0, 8.0, 10.0])
    # every seed won: still the smallest two-sided p with 5 differences is 2 / 32
    assert c.won == 5 and c.p_value == pytest.approx(2 / 32)
    assert "cannot fall below 0.0625" in c.note


def test_all_zero_differences_give_no_p_value():
    c = paired_comparison([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert c.tied == 3 and c.won == 0 and math.isnan(c.p_value)
    assert "zero" in c.note


def test_ties_are_left_out_and_availability_wins_upwards():
    c = paired_comparison([0.9, 0.95, 0.8, 1.0, 0.97, 0.93, 0.99], [0.8, 0.9, 0.8, 0.9, 0.9, 0.9, 0.9],
                          lower_is_better=False)
    assert c.won == 6 and c.tied == 1 and c.lost == 0
    assert "tied" in c.note
    assert c.p_value == pytest.approx(stats.wilcoxon([0.1, 0.05, 0.1, 0.07, 0.03, 0.09]).pvalue)


def test_missing_seeds_are_not_paired():
    c = paired_comparison([1.0, float("nan"), 2.0], [1.5, 1.0, float("nan")])
    assert c.n == 1 and c.won == 1
    with pytest.raises(ValueError):
        paired_comparison([1.0], [1.0, 2.0])


def test_summarise_means_and_pairs_within_and_across_variants():
    from pgnss_graph.evaluation.sweep_stats import summarise

    rows = []
    for seed, (a5, a20, b5) in {1: (1.0, 2.0, 1.5), 2: (1.2, 2.6, 1.1), 3: (0.8, 1.9, 1.4)}.items():
        for var, traj, v in (("lag=5", "fgo", a5), ("lag=20", "fgo", a20), ("lag=5", "wls", b5)):
            rows.append({"scenario": "s", "variant": var, "seed": seed, "trajectory": traj, "status": "ok",
                         "h_mean_m": v, "h_p95_m": 2 * v, "availability": 1.0})
    rows.append({"scenario": "s", "variant": "lag=5", "seed": 4, "trajectory": "fgo", "status": "failed",
                 "h_mean_m": None, "h_p95_m": None, "availability": None})
    s = summarise(rows, [("fgo", "wls"), ("fgo [lag=5]", "fgo [lag=20]")])
    m = next(e for e in s["means"] if (e["variant"], e["trajectory"]) == ("lag=5", "fgo"))
    assert m["n_seeds"] == 3 and m["h_mean_m"]["mean"] == pytest.approx(1.0)  # the failed cell is out
    assert m["h_mean_m"]["median"] == pytest.approx(1.0) and m["h_p95_m"]["median"] == pytest.approx(2.0)
    within = [p for p in s["pairs"] if p["variant"] == "lag=5"]
    assert len(within) == 1 and within[0]["h_mean_m"]["won"] == 2  # fgo beats wls on seeds 1 and 3
    across = [p for p in s["pairs"] if p["variant"] == "lag=5 vs lag=20"]
    assert len(across) == 1
    c = across[0]["h_mean_m"]
    assert c["n"] == 3 and c["won"] == 3 and c["diff"]["mean"] == pytest.approx(np.mean([-1.0, -1.4, -1.1]))


def test_pooled_scenarios_pair_each_city_with_itself():
    from pgnss_graph.evaluation.sweep_stats import POOLED, pool_scenarios, summarise

    # three cities, one seed each (the same seed number: the pool must not merge them)
    vals = {"arctic": (0.2, 0.3), "midtown": (1.0, 2.3), "supertall": (3.4, 4.9)}
    rows = [{"scenario": sc, "variant": "", "seed": 7, "trajectory": t, "status": "ok", "h_mean_m": v,
             "h_p95_m": 2 * v, "availability": 1.0}
            for sc, (a, b) in vals.items() for t, v in (("fusion", a), ("ukf", b))]
    s = summarise(rows + pool_scenarios(rows), [("fusion", "ukf")])
    per_city = [p for p in s["pairs"] if p["scenario"] != POOLED]
    assert len(per_city) == 3 and all(p["h_mean_m"]["n"] == 1 for p in per_city)
    pooled = next(p for p in s["pairs"] if p["scenario"] == POOLED)["h_mean_m"]
    d = [a - b for a, b in vals.values()]
    assert pooled["n"] == 3 and pooled["won"] == 3 and pooled["diff"]["mean"] == pytest.approx(np.mean(d))
    m = next(e for e in s["means"] if (e["scenario"], e["trajectory"]) == (POOLED, "ukf"))
    assert m["n_seeds"] == 3 and m["h_mean_m"]["mean"] == pytest.approx(np.mean([0.3, 2.3, 4.9]))
    assert m["h_mean_m"]["median"] == pytest.approx(2.3)
    assert {r["scenario"] for r in rows} == set(vals)  # the cell rows themselves are untouched


def test_pairs_on_common_epochs_leave_out_the_epochs_one_side_lacks():
    """A filter that starts late is compared with the graph on the epochs both have: per seed,
    each side's mean over those (explicit arrays here), paired as any other metric."""
    from pgnss_graph.evaluation.sweep_stats import COMMON, summarise

    t = np.arange(10.0)
    hard = np.r_[np.full(3, 20.0), np.ones(7)]  # the start-up epochs are the hard ones
    per_epoch = {}
    rows = []
    for seed, off in ((1, 0.0), (2, 0.3), (3, -0.2)):
        graph = hard + off
        filt = np.r_[np.full(3, np.nan), 0.5 * np.ones(7)]  # no solution at the start
        for traj, h in (("graph", graph), ("filter", filt)):
            per_epoch[(seed, traj)] = (t + 1e-5, h)  # a time tag a few microseconds apart still matches
            ok = np.isfinite(h)
            rows.append({"scenario": "s", "variant": "v", "seed": seed, "trajectory": traj, "status": "ok",
                         "h_mean_m": float(h[ok].mean()), "h_p95_m": float(np.percentile(h[ok], 95)),
                         "availability": float(ok.mean())})
    s = summarise(rows, [("graph", "filter")], epoch_errors=lambda r: per_epoch[(r["seed"], r["trajectory"])])
    p = s["pairs"][0]
    # on their own means the graph looks worse by ~6 m (its mean has the start in it) ...
    assert p["h_mean_m"]["diff"]["mean"] == pytest.approx(np.mean([1 + 5.7 - 0.5 + o for o in (0.0, 0.3, -0.2)]))
    # ... on the shared epochs it is 0.5 m + its offset worse, seed by seed
    assert p[COMMON]["diff"]["mean"] == pytest.approx(np.mean([0.5, 0.8, 0.3]))
    assert p["common_epochs"] == [7, 7, 7] and p[COMMON]["won"] == 0
    # without per-epoch errors (or none shared) there is no such metric
    assert COMMON not in summarise(rows, [("graph", "filter")])["pairs"][0]
    none = summarise(rows, [("graph", "filter")], epoch_errors=lambda r: None)
    assert COMMON not in none["pairs"][0]


def test_the_report_says_what_a_pooled_sample_is():
    from pgnss_graph.evaluation.sweep_stats import POOLED, pool_scenarios, summarise
    from pgnss_graph.sweep.report import summary_markdown
    from pgnss_graph.sweep.spec import SweepSpec

    rows = [{"scenario": sc, "variant": "default", "seed": 1, "method": t, "trajectory": t, "status": "ok",
             "h_mean_m": v, "h_p95_m": 2 * v, "availability": 1.0}
            for sc, (a, b) in {"a": (0.2, 0.3), "b": (1.0, 2.3)}.items() for t, v in (("fusion_batch", a), ("ukf", b))]
    spec = SweepSpec(scenarios=["a.yaml", "b.yaml"], methods=["fusion_batch", "ukf"], pool_scenarios=True,
                     pairings=[("fusion_batch", "ukf")])
    md = summary_markdown(spec, summarise(rows + pool_scenarios(rows), spec.pairings), rows, {})
    pooled = md[md.index(f"## {POOLED} [default]"):]
    assert "one sample (`pool_scenarios`)" in pooled and "| ukf | 2 | 1.30 ± " in pooled
    assert "| fusion_batch − ukf | h_mean_m | 2 | -0.70 ± " in pooled
