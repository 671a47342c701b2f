"""Markdown tables of a run (``metrics.json``) and one line per method of ``pgnss run``.

The functions take the plain dictionaries of a run folder's ``metrics.json`` (``RunResult.metrics``)
or dictionaries of the same shape (:func:`pgnss_graph.analysis.comparison.method_metrics` builds
one from trajectories), and return GitHub-flavoured markdown strings. No I/O, except
:func:`notebook_run_dir`, which picks (and creates the parent of) a run folder.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Iterable, Sequence

#: Columns of the comparison table: (metrics.json key, header, format).
TABLE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("h_mean_m", "H mean (m)", "{:.2f}"), ("h_rms_m", "H RMS (m)", "{:.2f}"),
    ("h_p50_m", "H p50 (m)", "{:.2f}"), ("h_p95_m", "H p95 (m)", "{:.2f}"),
    ("h_max_m", "H max (m)", "{:.2f}"), ("v_rms_m", "V RMS (m)", "{:.2f}"),
    ("availability", "availability", "{:.1%}"), ("runtime_s", "runtime (s)", "{:.3f}"))

#: Columns of the table restricted to epochs with corrected signals (``metrics['nlos_epochs']``).
NLOS_EPOCH_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("h_mean_m", "H mean (m)", "{:.2f}"), ("h_std_m", "H std (m)", "{:.2f}"),
    ("h_rms_m", "H RMS (m)", "{:.2f}"), ("availability", "availability", "{:.1%}"),
    ("n_epochs", "epochs", "{}"))

#: What each method of ``pgnss run`` is (one line each, for tables and notebooks). "Causal":
#: every output uses only events stamped at or before its epoch; "looks ahead": offline.
METHOD_NOTES: dict[str, str] = {
    "ls": "snapshot least squares, every signal equal weight (causal)",
    "wls": "snapshot weighted least squares: elevation / C/N0 weights, robust reweighting, FDE (causal)",
    "dgnss": "snapshot code-differential against the base station (causal)",
    "wls_nc": "WLS with the fgo_fixed_lag navigator's causal NLOS decisions (LiDAR exclusion / "
              "mirror-image correction, each made at that epoch's predicted pose)",
    "fgo_batch_raw": "batch factor graph on the uncorrected pseudoranges: no NLOS handling, what the "
                     "corrections gain (offline, looks ahead)",
    "fgo_batch": "batch factor graph (pseudorange, Doppler, motion) over the fgo_fixed_lag navigator's "
                 "records and causal decisions, re-decided at the smoothed poses for graph.batch_passes "
                 "rounds (offline, looks ahead)",
    "fgo_fixed_lag": "causal navigator: GNSS factors with LiDAR NLOS decisions at the predicted pose, "
                     "iSAM2 fixed lag; each state as it leaves the window (delayed by graph.lag_s)",
    "fgo_fixed_lag_filter": "the fgo_fixed_lag navigator's zero-delay output (what a live system has at once)",
    "fusion_fixed_lag": "causal navigator: GNSS + LiDAR odometry + city-model priors + NLOS decisions "
                        "(LiDAR walls, city-model ray casting, online C/N0 envelope) at the prediction; "
                        "lag-smoothed output",
    "fusion_fixed_lag_filter": "the fusion navigator's zero-delay output",
    "fusion_batch": "batch over the fusion navigator's records (decisions, odometry, city-model matches), "
                    "re-decided and re-matched at the smoothed poses for fusion.batch_passes rounds "
                    "(offline, looks ahead)",
    "ukf": "the reference unscented Kalman filter of Shetty & Gao (section VI) on the fusion "
           "navigator's front end (causal, zero-delay)",
    "ukf_smoothed": "the UKF's pass smoothed offline (unscented Rauch-Tung-Striebel over the whole drive; "
                    "looks ahead): the smoother the graph's smoothers are paired with",
}


def notebook_run_dir(name: str) -> Path:
    """A fresh folder for a notebook's outputs: under ``$PGNSS_NOTEBOOK_OUT`` when set (the
    notebook tests point it to pytest's ``tmp_path``), else a new temporary folder (never the
    repository).

    Parameters
    ----------
    name : name of the folder inside the parent

    Returns
    -------
    Path
        ``<parent>/<name>``; the parent exists, the folder itself not yet (``pg.run`` creates it)
    """
    parent = os.environ.get("PGNSS_NOTEBOOK_OUT")
    base = Path(parent) if parent else Path(tempfile.mkdtemp(prefix="pgnss_nb_"))
    base.mkdir(parents=True, exist_ok=True)
    return base / name


def format_value(v, fmt: str) -> str:
    """``fmt.format(v)``, or "–" for None and non-finite numbers."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return fmt.format(v)


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    """A GitHub-flavoured markdown table from a header and rows of cells (``str()`` of each)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def comparison_table(methods: dict[str, dict], columns: Sequence[tuple[str, str, str]] = TABLE_COLUMNS,
                     sort_by: str | None = "h_mean_m") -> str:
    """The comparison table of a run (``metrics.json['methods']``) as markdown.

    Parameters
    ----------
    methods : method name -> its metrics entry (key -> value)
    columns : (key, header, format) per column; missing or non-finite values print as "–"
    sort_by : key to sort the rows by (ascending, missing last); None keeps the given order

    Returns
    -------
    str
        markdown, one row per method
    """
    names = list(methods)
    if sort_by is not None:
        def key(n):
            v = methods[n].get(sort_by)
            return (v is None or not math.isfinite(v), v if v is not None else 0.0)

        names.sort(key=key)
    rows = [[n] + [format_value(methods[n].get(k), f) for k, _, f in columns] for n in names]
    return markdown_table(["method"] + [h for _, h, _ in columns], rows)


def fusion_table(fusion: dict) -> str:
    """The fusion section of a run (``metrics.json['fusion']``) as a two-column markdown table:
    odometry drift, city-model matches per estimator (accepted, errors, NEES against its 95 %
    band)."""
    f = format_value
    od = fusion.get("odometry", {})
    rows = [["pseudorange mode", fusion.get("pseudorange_mode", "–")],
            ["city-model NLOS elimination (fusion.city_model_nlos)", fusion.get("city_model_nlos", "–")],
            ["LiDAR frames registered", f(od.get("frames_registered"), "{}")],
            ["relative poses / epochs", f"{od.get('relative_poses', '–')} / {od.get('epochs', '–')}"],
            ["odometry distance (m)", f(od.get("distance_m"), "{:.1f}")],
            ["odometry drift (% of distance, 3D / horizontal)",
             f"{f(od.get('drift_pct_of_distance'), '{:.2f}')} / {f(od.get('drift_h_pct_of_distance'), '{:.2f}')}"],
            ["relative translation error median / p95 (m)",
             f"{f(od.get('rel_trans_err_median_m'), '{:.3f}')} / {f(od.get('rel_trans_err_p95_m'), '{:.3f}')}"]]
    for name, m in fusion.get("matching", {}).items():
        if not isinstance(m, dict):
            continue
        band = m.get("nees_band_95")
        nees = (f"{f(m.get('nees_mean'), '{:.2f}')} ({band[0]:.2f}–{band[1]:.2f}, "
                f"{'consistent' if m.get('nees_consistent') else 'not consistent'})" if band
                else f(m.get("nees_mean"), "{:.2f}"))
        rows += [[f"{name}: matches accepted / attempted", f"{m.get('n_accepted', '–')} / {m.get('n_attempted', '–')}"],
                 [f"{name}: match H error mean / p95 (m)",
                  f"{f(m.get('h_err_mean_m'), '{:.2f}')} / {f(m.get('h_err_p95_m'), '{:.2f}')}"],
                 [f"{name}: match NEES mean (95 % band)", nees]]
    return markdown_table(["fusion", "value"], rows)


def nlos_scores_table(scores: dict[str, dict]) -> str:
    """Precision / recall blocks (``evaluation.nlos_metrics.nlos_scores``: 'precision',
    'recall', 'n_flagged', 'n_true', 'n_evaluated') side by side, one row per detector."""
    f = format_value
    rows = [[name, f(s.get("precision"), "{:.3f}"), f(s.get("recall"), "{:.3f}"),
             s.get("n_flagged", "–"), s.get("n_true", "–"), s.get("n_evaluated", "–")]
            for name, s in scores.items()]
    return markdown_table(["detector", "precision", "recall", "flagged", "truly NLOS", "evaluated"], rows)


__all__ = ["TABLE_COLUMNS", "NLOS_EPOCH_COLUMNS", "METHOD_NOTES", "notebook_run_dir", "format_value",
           "markdown_table", "comparison_table", "fusion_table", "nlos_scores_table"]
