"""Estimators compared on one data set: errors against the truth, per-epoch latency, paired
errors on common epochs, city-model match counts.

Everything takes :class:`~pgnss_graph.trajectory.Trajectory` objects (what every estimator
returns: ``nav.trajectory()``, ``pg.solve_batch(nav)``, ``ukf.trajectory()``, the run's
``res.trajectories``) or a navigator's ``records``, and returns dictionaries or markdown.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..evaluation.metrics import MatchedErrors, error_stats, match
from ..trajectory import Trajectory
from .tables import format_value, markdown_table


def method_errors(trajectory: Trajectory, truth: Trajectory) -> MatchedErrors:
    """A trajectory's errors against the truth, matched as the run's ``metrics.json`` does
    (``evaluation.metrics.match``): per truth epoch in its span, ENU error (m) and availability."""
    return match(trajectory, truth)


def latency_summary(trajectory: Trajectory) -> dict[str, float]:
    """Per-epoch processing time of an online estimator (``Trajectory.latency_s``), in ms:
    'p50_ms', 'p95_ms', 'max_ms', 'mean_ms' and 'n' (epochs with a latency); NaN (n = 0) for
    snapshot and batch solutions, which have none."""
    lat = getattr(trajectory, "latency_s", None)
    lat = np.zeros(0) if lat is None else np.asarray(lat, float)
    lat = lat[np.isfinite(lat)] * 1e3
    if lat.size == 0:
        return {"p50_ms": float("nan"), "p95_ms": float("nan"), "max_ms": float("nan"),
                "mean_ms": float("nan"), "n": 0}
    return {"p50_ms": float(np.median(lat)), "p95_ms": float(np.percentile(lat, 95)),
            "max_ms": float(np.max(lat)), "mean_ms": float(np.mean(lat)), "n": int(lat.size)}


def kind_of(trajectory: Trajectory) -> str:
    """'offline (looks ahead)' for a batch solve, 'online' for an estimator with per-epoch
    latencies, else 'snapshot'."""
    if trajectory.info.get("looks_ahead"):
        return "offline (looks ahead)"
    return "online" if latency_summary(trajectory)["n"] else "snapshot"


def latency_table(trajectories: dict[str, Trajectory], names: Sequence[str] | None = None) -> str:
    """Per-epoch latency of each method (:func:`latency_summary`) and its total runtime (s),
    markdown; snapshot and batch solutions show "–" for the latency."""
    rows = []
    for n in names if names is not None else list(trajectories):
        r = trajectories[n]
        s = latency_summary(r)
        f = format_value
        rows.append([n, f(s["p50_ms"], "{:.1f}"), f(s["p95_ms"], "{:.1f}"), f(s["max_ms"], "{:.1f}"),
                     f(float(r.runtime_s), "{:.2f}"), kind_of(r)])
    return markdown_table(["method", "latency p50 (ms)", "latency p95 (ms)", "latency max (ms)", "runtime (s)",
                           "kind"], rows)


def method_metrics(trajectories: dict[str, Trajectory], truth: Trajectory) -> dict[str, dict]:
    """The ``metrics.json['methods']`` entries of trajectories computed outside a run (for
    ``tables.comparison_table``): error statistics against the truth (``ErrorStats`` fields,
    metres), 'runtime_s', 'epoch_latency_p50_ms' / 'epoch_latency_p95_ms' (None without
    latencies) and 'online' (False for a batch that looks ahead)."""
    out = {}
    for name, tr in trajectories.items():
        s = error_stats(match(tr, truth))
        lat = latency_summary(tr)
        e = s.as_dict()
        e.update({"runtime_s": float(tr.runtime_s) if np.isfinite(tr.runtime_s) else 0.0,
                  "epoch_latency_p50_ms": lat["p50_ms"] if lat["n"] else None,
                  "epoch_latency_p95_ms": lat["p95_ms"] if lat["n"] else None,
                  "online": not tr.info.get("looks_ahead", False)})
        out[name] = e
    return out


def paired_comparison(a: MatchedErrors, b: MatchedErrors, t_from_s: float | None = None) -> dict[str, float]:
    """Horizontal errors of two methods on the evaluation epochs where both have a solution
    (and, with ``t_from_s``, whose GPS time is at least ``t_from_s``).

    Returns
    -------
    dict
        'n' (common epochs), 'a_mean_m', 'b_mean_m', 'a_p95_m', 'b_p95_m', 'mean_diff_m'
        (b - a: positive when ``a`` is better), 'ratio' (b_mean / a_mean), 'a_better_share'
        (share of the common epochs where ``a``'s error is smaller); NaN when n = 0
    """
    ta, tb = np.round(a.t_gps_s, 3), np.round(b.t_gps_s, 3)
    common, ia, ib = np.intersect1d(ta, tb, return_indices=True)
    ok = a.available[ia] & b.available[ib]
    if t_from_s is not None:
        ok &= common >= round(float(t_from_s), 3)
    ha, hb = a.horizontal_m[ia][ok], b.horizontal_m[ib][ok]
    if ha.size == 0:
        return {k: float("nan") for k in ("a_mean_m", "b_mean_m", "a_p95_m", "b_p95_m", "mean_diff_m", "ratio",
                                          "a_better_share")} | {"n": 0}
    return {"n": int(ha.size), "a_mean_m": float(ha.mean()), "b_mean_m": float(hb.mean()),
            "a_p95_m": float(np.percentile(ha, 95)), "b_p95_m": float(np.percentile(hb, 95)),
            "mean_diff_m": float(hb.mean() - ha.mean()), "ratio": float(hb.mean() / ha.mean()),
            "a_better_share": float(np.mean(ha < hb))}


def paired_table(pairs: Sequence[tuple[str, str, str, dict]]) -> str:
    """Markdown of paired comparisons: rows (a, b, what, :func:`paired_comparison` result)."""
    f = format_value
    rows = [[a, b, what, c["n"], f(c["a_mean_m"], "{:.2f}"), f(c["b_mean_m"], "{:.2f}"),
             f(c["mean_diff_m"], "{:+.2f}"), f(c["ratio"], "{:.2f}"), f(c["a_p95_m"], "{:.2f}"),
             f(c["b_p95_m"], "{:.2f}"), f(c["a_better_share"], "{:.0%}")] for a, b, what, c in pairs]
    return markdown_table(["a", "b", "epochs", "n", "a H mean (m)", "b H mean (m)", "b - a (m)", "b / a",
                           "a H p95 (m)", "b H p95 (m)", "a better at"], rows)


def reason_key(reason: str) -> str:
    """A rejection reason without its numbers: its words up to the first number, comparison or
    bracket after a word, leading numbers skipped ('fitness 0.21 < 0.35' -> 'fitness'; '26 features
    match the model (< 30)' -> 'features match the model')."""
    words: list[str] = []
    for raw in reason.split():
        w = raw.strip("(),;")
        if any(c.isdigit() for c in w) or w in ("<", ">", "<=", ">=") or raw.startswith("("):
            if words:
                break
            continue
        if w:
            words.append(w)
    return " ".join(words) or "rejected"


def rejection_reasons(priors) -> dict[str, int]:
    """Counts of rejected city-model matches (``PriorMatch`` with ``ok`` False) by their reason
    without its numbers (:func:`reason_key`), most common first."""
    out: dict[str, int] = {}
    for pm in priors:
        if pm.ok:
            continue
        key = reason_key(pm.reason)
        out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items(), key=lambda x: -x[1]))


def match_counts(records) -> dict:
    """City-model matches of a navigator's (or the UKF's) ``records``: 'n_attempted',
    'n_accepted' and 'rejected' (reason -> count, :func:`rejection_reasons`)."""
    pri = [r.prior for r in records if getattr(r, "prior", None) is not None]
    return {"n_attempted": len(pri), "n_accepted": int(sum(pm.ok for pm in pri)), "rejected": rejection_reasons(pri)}


__all__ = ["method_errors", "latency_summary", "kind_of", "latency_table", "method_metrics", "paired_comparison",
           "paired_table", "reason_key", "rejection_reasons", "match_counts"]
