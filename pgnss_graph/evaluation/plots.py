"""Figures of a run: error over time, error CDF, trajectories over building footprints.

Functions take the evaluated errors (``metrics.MatchedErrors``) and return the saved path; they
use matplotlib's Agg backend (no screen needed) and can be called from notebooks too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .metrics import MatchedErrors

COLORS = {"ls": "#9e9e9e", "wls": "#1f77b4", "wls_nc": "#17becf", "dgnss": "#8c564b",
          "fgo_batch": "#d62728", "fgo_fixed_lag": "#ff7f0e", "fusion_batch": "#2ca02c",
          "fusion_fixed_lag": "#bcbd22", "ukf": "#9467bd", "fgo_fixed_lag_filter": "#f7b6d2",
          "fusion_fixed_lag_filter": "#dbdb8d", "ukf_smoothed": "#c5b0d5"}


def pyplot():
    """matplotlib.pyplot on the headless Agg backend (figures are saved, never shown)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: str | Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _footprints(ax, footprints_xy: list[np.ndarray] | None) -> None:
    """Building footprints ((k, 2) ENU polygons) as grey fills."""
    for xy in footprints_xy or []:
        ring = np.vstack([xy, xy[:1]])
        ax.fill(ring[:, 0], ring[:, 1], color="#dddddd", ec="#999999", lw=0.5)


def error_over_time(errors: dict[str, MatchedErrors], path: str | Path, title: str = "") -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    t0 = min(float(m.t_gps_s[0]) for m in errors.values() if m.t_gps_s.size)
    for name, m in errors.items():
        h = np.where(m.available, m.horizontal_m, np.nan)
        ax.plot(m.t_gps_s - t0, h, lw=1.0, label=name, color=COLORS.get(name))
    ax.set_xlabel("time since start (s)")
    ax.set_ylabel("horizontal error (m)")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.grid(alpha=0.3)
    ax.legend(ncol=4, fontsize=8)
    ax.set_title(title or "Horizontal error over time")
    return _save(plt, fig, path)


def error_cdf(errors: dict[str, MatchedErrors], path: str | Path, title: str = "") -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, m in errors.items():
        h = np.sort(m.horizontal_m[m.available])
        if h.size == 0:
            continue
        # CDF over all evaluation epochs: unavailable epochs count as never within any error.
        frac = np.arange(1, h.size + 1) / max(m.available.size, 1)
        ax.plot(h, frac, lw=1.3, label=name, color=COLORS.get(name))
    ax.set_xscale("log")
    ax.set_xlabel("horizontal error (m)")
    ax.set_ylabel("fraction of epochs")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title or "Horizontal error CDF")
    return _save(plt, fig, path)


def trajectories_over_map(tracks_enu: dict[str, np.ndarray], path: str | Path,
                          footprints_xy: list[np.ndarray] | None = None,
                          truth_enu: np.ndarray | None = None, title: str = "") -> Path:
    """Tracks (name -> (n, 3) ENU) over building footprints ((k, 2) polygons, ENU)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 8))
    _footprints(ax, footprints_xy)
    if truth_enu is not None:
        ax.plot(truth_enu[:, 0], truth_enu[:, 1], "k-", lw=2.0, label="truth", alpha=0.6)
    for name, p in tracks_enu.items():
        ax.plot(p[:, 0], p[:, 1], ".-", ms=2, lw=0.6, label=name, color=COLORS.get(name))
    allp = np.vstack([p for p in tracks_enu.values() if len(p)] + ([truth_enu] if truth_enu is not None else []))
    allp = allp[np.isfinite(allp).all(axis=1)]
    if allp.size:
        lo, hi = np.percentile(allp[:, :2], 1, axis=0), np.percentile(allp[:, :2], 99, axis=0)
        pad = 0.15 * max(hi - lo) + 20.0
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(fontsize=8)
    ax.set_title(title or "Trajectories")
    return _save(plt, fig, path)


ACTION_STYLE = {"los": ("#2ca02c", "o", "LOS"), "corrected": ("#ff7f0e", "s", "NLOS corrected"),
                "excluded": ("#d62728", "x", "NLOS excluded"), "downweighted": ("#9467bd", "^", "NLOS down-weighted"),
                "model_blocked": ("#8c564b", "x", "blocked by the model, excluded")}


def skyplot(view, path: str | Path, title: str = "", truth_nlos: np.ndarray | None = None) -> Path:
    """Polar skyplot: top edges of buildings and satellites coloured by the decision.

    ``view`` has ``edges`` (perception.skyplot.TopEdges), ``sat``, ``az_rad``, ``el_rad``,
    ``action``; ``truth_nlos`` (optional, same length) rings the truly NLOS ones.
    """
    plt = pyplot()
    fig = plt.figure(figsize=(6.5, 6.5))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_rlim(90, 0)
    ax.set_rticks([0, 15, 30, 45, 60, 75])
    e = view.edges
    for i in range(len(e)):
        az, el = e.polyline(i)
        ax.plot(az, np.degrees(el), "-", color="#555555", lw=1.2)
        ax.fill_between(az, np.degrees(el), 0, color="#bbbbbb", alpha=0.35)
    seen = set()
    for k in range(len(view.sat)):
        c, mk, lab = ACTION_STYLE.get(str(view.action[k]), ("k", "o", str(view.action[k])))
        ax.plot(view.az_rad[k], np.degrees(view.el_rad[k]), mk, color=c, ms=8,
                label=None if lab in seen else lab)
        seen.add(lab)
        if truth_nlos is not None and truth_nlos[k]:
            ax.plot(view.az_rad[k], np.degrees(view.el_rad[k]), "o", mfc="none", mec="k", ms=13,
                    label=None if "truly NLOS" in seen else "truly NLOS")
            seen.add("truly NLOS")
        ax.annotate(str(view.sat[k]), (view.az_rad[k], np.degrees(view.el_rad[k])), fontsize=7,
                    xytext=(4, 4), textcoords="offset points")
    if seen:
        ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.12), fontsize=8)
    ax.set_title(title or "Skyplot with top edges of buildings", pad=18)
    return _save(plt, fig, path)


def _ellipse_xy(cov2: np.ndarray, scale: float, n: int = 48) -> np.ndarray:
    """(n, 2) points of the ellipse x^T cov^-1 x = scale^2."""
    w, v = np.linalg.eigh(cov2)
    a = np.linspace(0, 2 * np.pi, n)
    return (v @ (np.sqrt(np.maximum(w, 0))[:, None] * scale * np.vstack([np.cos(a), np.sin(a)]))).T


def priors_over_map(prior_p_enu_m: np.ndarray, prior_cov_enu_m2: np.ndarray, path: str | Path,
                    footprints_xy: list[np.ndarray] | None = None, track_enu: np.ndarray | None = None,
                    truth_enu: np.ndarray | None = None, track_name: str = "fusion_batch",
                    title: str = "", every: int = 1) -> Path:
    """City-model priors (m, 3) with their 95 % horizontal covariance ellipses (m, 3, 3), over the
    footprints; left the whole run (ellipses magnified 10x to be visible at that scale), right a
    zoom at true scale around the prior with the largest ellipse."""
    from scipy.stats import chi2

    plt = pyplot()
    k95 = float(np.sqrt(chi2.ppf(0.95, 2)))
    fig, axes = plt.subplots(1, 2, figsize=(14, 7))
    sel = np.arange(0, len(prior_p_enu_m), max(int(every), 1))
    if len(prior_p_enu_m):
        big = int(np.argmax([np.trace(c[:2, :2]) for c in prior_cov_enu_m2]))
        c = prior_p_enu_m[big, :2]
    else:
        c = np.zeros(2)
    for ax, mag, zoom in ((axes[0], 10.0, False), (axes[1], 1.0, True)):
        _footprints(ax, footprints_xy)
        if truth_enu is not None:
            ax.plot(truth_enu[:, 0], truth_enu[:, 1], "k-", lw=1.5, alpha=0.6, label="truth")
        if track_enu is not None:
            ax.plot(track_enu[:, 0], track_enu[:, 1], "-", lw=0.8, color=COLORS.get(track_name), label=track_name)
        idx = np.nonzero(np.hypot(*(prior_p_enu_m[:, :2] - c).T) < 40.0)[0] if zoom else sel
        for i in idx:
            e = _ellipse_xy(prior_cov_enu_m2[i][:2, :2], k95 * mag) + prior_p_enu_m[i, :2]
            ax.plot(e[:, 0], e[:, 1], "-", color="#2ca02c", lw=0.7, alpha=0.8)
        ax.plot(prior_p_enu_m[idx, 0], prior_p_enu_m[idx, 1], ".", ms=3, color="#2ca02c",
                label="city-model priors (95 %" + (f", x{mag:.0f})" if mag != 1 else ")"))
        if zoom:
            ax.set_xlim(c[0] - 30, c[0] + 30)
            ax.set_ylim(c[1] - 30, c[1] + 30)
            ax.set_title("zoom at true scale, around the least constrained prior")
        else:
            pts = prior_p_enu_m[:, :2] if len(prior_p_enu_m) else np.zeros((1, 2))
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            pad = 0.1 * max(hi - lo) + 20.0
            ax.set_xlim(lo[0] - pad, hi[0] + pad)
            ax.set_ylim(lo[1] - pad, hi[1] + pad)
            ax.set_title(title or "City-model priors and their covariance")
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        ax.legend(fontsize=8, loc="upper right")
    return _save(plt, fig, path)


def nees_over_time(t_s: np.ndarray, nees: np.ndarray, path: str | Path, dof: int = 3,
                   title: str = "", window: int = 30) -> Path:
    """NEES of each match (dots), its running mean over ``window`` matches, the per-sample 95 %
    chi-square interval, and the 95 % band of the time-average over the whole run."""
    from scipy.stats import chi2

    from .consistency import nees_band

    plt = pyplot()
    t = np.asarray(t_s, float)
    v = np.asarray(nees, float)
    ok = np.isfinite(v)
    t, v = t[ok], v[ok]
    fig, ax = plt.subplots(figsize=(10, 4))
    t0 = t[0] if t.size else 0.0
    ax.semilogy(t - t0, np.maximum(v, 1e-3), ".", ms=3, color="#2ca02c", label="NEES per match")
    if v.size >= window:
        run = np.convolve(v, np.ones(window) / window, mode="valid")
        ax.semilogy(t[window - 1:] - t0, run, "-", color="#1f77b4", lw=1.2, label=f"running mean ({window})")
    lo1, hi1 = chi2.ppf([0.025, 0.975], dof)
    ax.axhspan(lo1, hi1, color="#cccccc", alpha=0.35, label=f"95 % of chi2({dof}) per sample")
    if v.size:
        lo, hi = nees_band(v.size, dof)
        ax.axhspan(lo, hi, color="#ff7f0e", alpha=0.35, label=f"95 % band of the mean ({v.size} matches)")
        ax.axhline(float(np.mean(v)), color="#d62728", lw=1.5, label=f"time-average {np.mean(v):.2f}")
    ax.axhline(dof, color="k", lw=0.6, ls="--")
    ax.set_xlabel("time since start (s)")
    ax.set_ylabel("NEES")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=3)
    ax.set_title(title or "City-model match NEES")
    return _save(plt, fig, path)


def odometry_over_time(errors: dict[str, MatchedErrors], t_s: np.ndarray, degeneracy: np.ndarray,
                       nis: np.ndarray, status: list[str], threshold_nis: float, degenerate_below: float,
                       path: str | Path, title: str = "") -> Path:
    """Why the fusion trusted or ignored the LiDAR: horizontal errors (top), each odometry
    interval's registration degeneracy (middle, log) and its gate NIS against the chi-square
    bound with the rejected intervals marked (bottom), on one time axis. ``t_s`` (n,), GPS s."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True, gridspec_kw={"height_ratios": [2, 1, 1]})
    t = np.asarray(t_s, float)
    t0 = min([t[0]] + [m.t_gps_s[0] for m in errors.values() if m.t_gps_s.size]) if t.size else 0.0
    for name, m in errors.items():
        axes[0].plot(m.t_gps_s - t0, m.horizontal_m, lw=1.0, label=name)
    axes[0].set_ylabel("horizontal error (m)")
    axes[0].legend(fontsize=8, ncol=3)
    st = np.asarray(status)
    rej = st == "rejected"
    for a in axes:
        for tr in t[rej]:
            a.axvline(tr - t0, color="#d62728", lw=0.6, alpha=0.5)
    axes[1].semilogy(t - t0, np.maximum(np.asarray(degeneracy, float), 1e-4), ".", ms=3, color="#9467bd")
    axes[1].axhline(degenerate_below, color="k", ls="--", lw=0.8, label=f"degenerate below {degenerate_below:g}")
    axes[1].set_ylabel("registration\neigenvalue ratio")
    axes[1].legend(fontsize=8)
    v = np.asarray(nis, float)
    ok = np.isfinite(v)
    axes[2].semilogy(t[ok & ~rej] - t0, np.maximum(v[ok & ~rej], 1e-3), ".", ms=3, color="#2ca02c", label="used")
    axes[2].semilogy(t[ok & rej] - t0, v[ok & rej], "x", ms=6, color="#d62728", label=f"rejected ({int(rej.sum())})")
    axes[2].axhline(threshold_nis, color="k", ls="--", lw=0.8, label=f"chi2(2) bound {threshold_nis:.1f}")
    axes[2].set_ylabel("odometry NIS")
    axes[2].set_xlabel("time since start (s)")
    axes[2].legend(fontsize=8, ncol=3)
    for a in axes:
        a.grid(alpha=0.3, which="both")
    axes[0].set_title(title or "LiDAR odometry: degeneracy and consistency")
    return _save(plt, fig, path)


def sweep_means(means: list[dict], path: str | Path, metric: str = "h_mean_m", title: str = "") -> Path:
    """Per-trajectory mean of ``metric`` across seeds with its confidence-interval bar, one panel
    row per (scenario, variant) (``means``: ``sweep_stats.summarise(...)['means']``)."""
    plt = pyplot()
    groups: dict[str, list[dict]] = {}
    for e in means:
        groups.setdefault(f"{e['scenario']} [{e['variant']}]", []).append(e)
    n = max(len(groups), 1)
    fig, axes = plt.subplots(n, 1, figsize=(9, 2.6 + 1.9 * n), squeeze=False)
    for ax, (name, es) in zip(axes[:, 0], groups.items()):
        es = sorted(es, key=lambda e: e["trajectory"])
        y = np.array([e[metric]["mean"] for e in es], float)
        lo = np.array([e[metric]["lo"] for e in es], float)
        hi = np.array([e[metric]["hi"] for e in es], float)
        err = np.vstack([np.where(np.isfinite(lo), y - lo, 0.0), np.where(np.isfinite(hi), hi - y, 0.0)])
        x = np.arange(len(es))
        ax.bar(x, y, color="0.75", edgecolor="0.3")
        ax.errorbar(x, y, yerr=err, fmt="none", ecolor="k", capsize=4)
        ax.set_xticks(x, [f"{e['trajectory']} (n={e[metric]['n']})" for e in es], fontsize=7, rotation=25,
                      ha="right")
        if metric != "availability":
            ax.set_ylim(bottom=0.0)  # an error is >= 0; a t interval of few seeds may reach below
        ax.set_ylabel({"h_mean_m": "2D mean error (m)", "h_p95_m": "2D p95 error (m)",
                       "availability": "availability"}.get(metric, metric))
        ax.set_title(name, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(plt, fig, path)
