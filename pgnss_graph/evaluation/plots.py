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
          "fusion_fixed_lag_filter": "#dbdb8d"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def error_over_time(errors: dict[str, MatchedErrors], path: str | Path, title: str = "") -> Path:
    plt = _plt()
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def error_cdf(errors: dict[str, MatchedErrors], path: str | Path, title: str = "") -> Path:
    plt = _plt()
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def trajectories_over_map(tracks_enu: dict[str, np.ndarray], path: str | Path,
                          footprints_xy: list[np.ndarray] | None = None,
                          truth_enu: np.ndarray | None = None, title: str = "") -> Path:
    """Tracks (name -> (n, 3) ENU) over building footprints ((k, 2) polygons, ENU)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 8))
    for xy in footprints_xy or []:
        ring = np.vstack([xy, xy[:1]])
        ax.fill(ring[:, 0], ring[:, 1], color="#dddddd", ec="#999999", lw=0.5)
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


ACTION_STYLE = {"los": ("#2ca02c", "o", "LOS"), "corrected": ("#ff7f0e", "s", "NLOS corrected"),
                "excluded": ("#d62728", "x", "NLOS excluded"), "downweighted": ("#9467bd", "^", "NLOS down-weighted")}


def skyplot(view, path: str | Path, title: str = "", truth_nlos: np.ndarray | None = None) -> Path:
    """Polar skyplot: top edges of buildings and satellites coloured by the decision.

    ``view`` has ``edges`` (perception.skyplot.TopEdges), ``sat``, ``az_rad``, ``el_rad``,
    ``action``; ``truth_nlos`` (optional, same length) rings the truly NLOS ones.
    """
    plt = _plt()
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
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
