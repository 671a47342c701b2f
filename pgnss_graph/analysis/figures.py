"""Figures of the analyses, as ``matplotlib.figure.Figure`` objects built without pyplot (no
global state, nothing saved: a notebook displays the returned figure, a script saves it with
``fig.savefig``).

NLOS: correction errors against the truth, the detector's precision-recall plane over its
thresholds. Estimators: error over time and its CDF, per-epoch latency, the lag sweep, a
robust-kernel ablation.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..evaluation.metrics import MatchedErrors
from ..evaluation.plots import COLORS
from .comparison import latency_summary
from .corrections import CorrectionErrors
from .detector import ThresholdSweep


def _figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _color(name: str, i: int):
    return COLORS.get(name, f"C{i % 10}")


# --------------------------------------------------------------------------------------------
# NLOS


def plot_correction_errors(ce: CorrectionErrors, title: str = ""):
    """Left: estimated against true excess path per corrected signal (m), by true state; right:
    histogram of the error (estimated - true, m). Returns a ``matplotlib.figure.Figure``."""
    fig = _figure((11, 4.2))
    ax1, ax2 = fig.subplots(1, 2)
    style = {"nlos_reflected": ("#ff7f0e", "o", "reflected (NLOS)"),
             "nlos_diffuse": ("#9467bd", "^", "diffuse (NLOS)"), "los": ("#2ca02c", "s", "truly LOS"),
             "": ("#7f7f7f", "x", "no truth row")}
    finite = np.isfinite(ce.true_excess_m)
    hi = float(np.nanmax(np.r_[ce.true_excess_m[finite], ce.est_excess_m, 1.0]))
    for s, (c, mk, lab) in style.items():
        m = ce.state == s
        if np.any(m):
            ax1.plot(np.nan_to_num(ce.true_excess_m[m]), ce.est_excess_m[m], mk, color=c, ms=5,
                     label=f"{lab} ({m.sum()})")
    ax1.plot([0, hi], [0, hi], "k--", lw=0.8, label="estimate = truth")
    ax1.set_xlabel("true excess path (m)")
    ax1.set_ylabel("mirror-image correction (m)")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    e = ce.error_m[np.isfinite(ce.error_m)]
    if e.size:
        lim = float(np.percentile(np.abs(e), 98)) + 1.0
        bins = np.linspace(-lim, lim, 31)
        for s, (c, _, lab) in style.items():
            m = (ce.state == s) & np.isfinite(ce.error_m)
            if np.any(m):
                ax2.hist(np.clip(ce.error_m[m], -lim, lim), bins=bins, color=c, alpha=0.6, label=lab)
        ax2.axvline(0, color="k", lw=0.8)
        ax2.legend(fontsize=8)
    ax2.set_xlabel("correction error: estimated - true excess (m, clipped at the 98th pct)")
    ax2.set_ylabel("signals")
    ax2.grid(alpha=0.3)
    fig.suptitle(title or f"Mirror-image corrections against the truth ({len(ce)} corrected signals)")
    return fig


def plot_threshold_sweep(sweep: ThresholdSweep, others: dict[str, dict] | None = None,
                         chosen: tuple[float, float | None] | None = None, title: str = ""):
    """Precision-recall of the LiDAR detector: one curve per C/N0 deficit threshold (points along
    it: the top-edge margins, labelled), other detectors' scores (name -> ``nlos_scores`` block)
    as stars, the configured thresholds (margin, deficit) ringed. Returns a
    ``matplotlib.figure.Figure``."""
    import matplotlib

    fig = _figure((7.5, 6))
    ax = fig.subplots()
    cmap = matplotlib.colormaps["viridis"]
    nd = sweep.deficits_db.size
    for j, d in enumerate(sweep.deficits_db):
        lab = "geometry only" if np.isnan(d) else f"C/N0 deficit > {d:g} dB"
        c = cmap(j / max(nd - 1, 1))
        g = np.isfinite(sweep.margins_deg)
        ax.plot(sweep.recall[g, j], sweep.precision[g, j], "o-", color=c, ms=4, lw=1.2, label=lab)
        if np.any(~g):  # C/N0 alone (no top-edge test): a square
            ax.plot(sweep.recall[~g, j], sweep.precision[~g, j], "s", color=c, ms=7, mec="k", mew=0.6,
                    label=None if j else "C/N0 deficit alone (squares)")
        if j == 0 or (chosen is not None and chosen[1] is not None and np.isclose(d, chosen[1])):
            for i, m in enumerate(sweep.margins_deg):
                if np.isfinite(sweep.precision[i, j]) and np.isfinite(m):
                    ax.annotate(f"{m:+g}°", (sweep.recall[i, j], sweep.precision[i, j]), fontsize=7,
                                xytext=(3, 3), textcoords="offset points", color=c)
    if chosen is not None:
        try:
            i, j = sweep.index(*chosen)
        except ValueError:
            i = j = None
        if i is not None:
            ax.plot(sweep.recall[i, j], sweep.precision[i, j], "o", ms=14, mfc="none", mec="r", mew=1.5,
                    label="configured thresholds")
    for k, (name, s) in enumerate((others or {}).items()):
        if s.get("precision") is not None and s.get("recall") is not None:
            ax.plot(s["recall"], s["precision"], "*", ms=15, color=["#d62728", "#1f77b4", "#8c564b"][k % 3],
                    label=name)
    ax.set_xlabel("recall (share of truly NLOS signals flagged)")
    ax.set_ylabel("precision (share of flags that are NLOS)")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(title or "LiDAR NLOS detector: precision-recall over thresholds (labels: top-edge margin)")
    return fig


# --------------------------------------------------------------------------------------------
# estimators


def plot_error_over_time(errors: dict[str, MatchedErrors], title: str = ""):
    """Horizontal error (m, symmetric-log scale) of each method over time since the first
    evaluation epoch. Returns a ``matplotlib.figure.Figure``."""
    fig = _figure((10, 4))
    ax = fig.subplots()
    t0 = min(float(m.t_gps_s[0]) for m in errors.values() if m.t_gps_s.size)
    for i, (name, m) in enumerate(errors.items()):
        ax.plot(m.t_gps_s - t0, np.where(m.available, m.horizontal_m, np.nan), lw=1.2, label=name,
                color=_color(name, i))
    ax.set_xlabel("time since start (s)")
    ax.set_ylabel("horizontal error (m)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(alpha=0.3)
    ax.legend(ncol=4, fontsize=8)
    ax.set_title(title or "Horizontal error over time")
    return fig


def plot_error_cdf(errors: dict[str, MatchedErrors], title: str = ""):
    """Cumulative distribution of the horizontal error (m, log scale) of each method over its
    available epochs. Returns a ``matplotlib.figure.Figure``."""
    fig = _figure((6.5, 4.2))
    ax = fig.subplots()
    for i, (name, m) in enumerate(errors.items()):
        h = np.sort(m.horizontal_m[m.available])
        if h.size:
            ax.step(h, np.arange(1, h.size + 1) / h.size, where="post", label=name, color=_color(name, i))
    ax.set_xscale("log")
    ax.set_xlabel("horizontal error (m)")
    ax.set_ylabel("share of epochs")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title or "Horizontal error CDF")
    return fig


def plot_latency(trajectories: dict, names: Sequence[str], title: str = ""):
    """Per-epoch processing time (``Trajectory.latency_s``, ms, log scale) of online estimators
    over time; methods without latencies are left out. Returns a ``matplotlib.figure.Figure``."""
    fig = _figure((10, 3.8))
    ax = fig.subplots()
    t0 = min(float(trajectories[n].t_gps_s[0]) for n in names)
    for i, n in enumerate(names):
        r = trajectories[n]
        if r.latency_s is None or not np.isfinite(r.latency_s).any():
            continue
        ax.plot(r.t_gps_s - t0, np.asarray(r.latency_s) * 1e3, "o-", ms=3, lw=1, color=_color(n, i),
                label=f"{n} (p95 {latency_summary(r)['p95_ms']:.0f} ms)")
    ax.set_yscale("log")
    ax.set_xlabel("time since start (s)")
    ax.set_ylabel("processing time of the epoch (ms)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title or "Per-epoch latency")
    return fig


def plot_lag_sweep(sweep, title: str = ""):
    """Left: mean and 95th-percentile horizontal error (m) against the lag (s), smoothed and
    zero-delay outputs, the batch as horizontal lines; right: per-epoch latency p50 / p95 (ms)
    against the lag. ``sweep``: a ``variants.LagSweep``. Returns a ``matplotlib.figure.Figure``."""
    fig = _figure((11, 4.2))
    ax1, ax2 = fig.subplots(1, 2)
    lags = sweep.lags_s
    st = [v.stats for v in sweep.fixed_lag]
    fs = [v.filter_stats for v in sweep.fixed_lag]
    ax1.plot(lags, [s.h_mean_m for s in st], "o-", color="#ff7f0e", label="fixed-lag smoothed: mean")
    ax1.plot(lags, [s.h_p95_m for s in st], "s--", color="#ff7f0e", label="fixed-lag smoothed: p95")
    if all(f is not None for f in fs):
        ax1.plot(lags, [f.h_mean_m for f in fs], "o-", color="#f7b6d2", label="zero-delay (filter): mean")
        ax1.plot(lags, [f.h_p95_m for f in fs], "s--", color="#f7b6d2", label="zero-delay (filter): p95")
    b = sweep.batch.stats
    ax1.axhline(b.h_mean_m, color="#d62728", lw=1, label=f"batch: mean {b.h_mean_m:.2f} m")
    ax1.axhline(b.h_p95_m, color="#d62728", lw=1, ls="--", label=f"batch: p95 {b.h_p95_m:.2f} m")
    ax1.set_xlabel("lag (s)")
    ax1.set_ylabel("horizontal error (m)")
    ax1.set_ylim(bottom=0)
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=7)
    la = [v.latency for v in sweep.fixed_lag]
    ax2.plot(lags, [x["p50_ms"] for x in la], "o-", color="#1f77b4", label="p50")
    ax2.plot(lags, [x["p95_ms"] for x in la], "s--", color="#1f77b4", label="p95")
    ax2.set_xlabel("lag (s)")
    ax2.set_ylabel("per-epoch latency (ms)")
    ax2.set_ylim(bottom=0)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(title or "The fixed-lag navigator over the window length")
    return fig


def plot_kernel_ablation(groups: dict[str, Sequence], title: str = "", zero_delay: Sequence[str] = ()):
    """Bar plot of a robust-kernel ablation: one panel per group (name -> ``variants.Variant``
    list), mean horizontal error (m) as bars and the 95th percentile as markers; groups named in
    ``zero_delay`` show their variants' zero-delay errors (``filter_stats``). Returns a
    ``matplotlib.figure.Figure``."""
    fig = _figure((4.2 * len(groups) + 1, 4.2))
    axes = np.atleast_1d(fig.subplots(1, len(groups)))
    for ax, (name, vs) in zip(axes, groups.items()):
        stats = [v.filter_stats if name in zero_delay else v.stats for v in vs]
        x = np.arange(len(vs))
        mean = [s.h_mean_m for s in stats]
        p95 = [s.h_p95_m for s in stats]
        colors = ["#7f7f7f" if v.label == "none" else {"huber": "#1f77b4", "cauchy": "#2ca02c", "dcs": "#9467bd"}
                  .get(v.label.split()[0], "#ff7f0e") for v in vs]
        ax.bar(x, mean, color=colors, alpha=0.85, label="H mean")
        ax.plot(x, p95, "kv", ms=6, label="H p95")
        ax.set_ylim(0, 1.3 * max(max(p95), max(mean), 1e-3))
        ax.set_xticks(x, [v.label for v in vs], rotation=45, ha="right", fontsize=8)
        ax.set_ylabel("horizontal error (m)")
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7, ncol=2, loc="upper center")
    fig.suptitle(title or "Robust-kernel ablation")
    return fig


__all__ = ["plot_correction_errors", "plot_threshold_sweep", "plot_error_over_time", "plot_error_cdf",
           "plot_latency", "plot_lag_sweep", "plot_kernel_ablation"]
