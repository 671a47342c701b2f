"""Library helpers for the research notebooks (``notebooks/``): tables, correction errors,
NLOS-detector threshold sweeps and their figures.

The notebooks stay thin: they run the pipeline (``pipeline.RunPipeline``) and call these
functions. The maths takes arrays and returns arrays or dataclasses (no I/O); reading the
simulator's ``satellites.csv`` is kept in ``read_signal_truth``, and the plot helpers build
``matplotlib.figure.Figure`` objects without pyplot (nothing is saved, the notebook displays them).

Records are the rows of the rover's ``gnss.observables.CodeObservables`` (one per epoch and
satellite); ``perception.run.PerceptionResult`` holds its decisions per record.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from .frames import azimuth_elevation
from .gnss.observables import CodeObservables
from .perception.cn0_model import Cn0Envelope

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

#: What each method of ``pgnss run`` is (one line each, for tables and notebooks).
METHOD_NOTES: dict[str, str] = {
    "ls": "snapshot least squares, every signal equal weight",
    "wls": "snapshot weighted least squares (elevation / C/N0 weights, robust reweighting, FDE)",
    "dgnss": "snapshot code-differential against the base station",
    "fgo_batch_raw": "batch factor graph on the uncorrected pseudoranges (the perception's first pass)",
    "wls_nc": "WLS after the LiDAR NLOS exclusion / mirror-image correction",
    "fgo_batch": "batch factor graph (pseudorange, Doppler, motion) on the LiDAR-corrected pseudoranges",
    "fgo_fixed_lag": "iSAM2 fixed-lag smoother on the same factors, lag-smoothed output",
    "fgo_fixed_lag_filter": "the fixed-lag smoother's zero-delay (filter) output",
    "fusion_fixed_lag": "fixed-lag fusion: GNSS + LiDAR odometry + city-model priors + ray-cast NLOS gate",
    "fusion_fixed_lag_filter": "the fusion smoother's zero-delay (filter) output",
    "fusion_batch": "batch fusion over the whole drive, matching re-done from the fixed-lag pass",
    "ukf": "the reference unscented Kalman filter of Shetty & Gao (section VI)",
}


# --------------------------------------------------------------------------------------------
# run folders and tables


def notebook_run_dir(name: str) -> Path:
    """A fresh folder for a notebook's run: under ``$PGNSS_NOTEBOOK_OUT`` when set (the notebook
    tests point it to pytest's ``tmp_path``), else a new temporary folder (never the repository).

    Parameters
    ----------
    name : name of the run folder inside the parent

    Returns
    -------
    Path
        ``<parent>/<name>`` (not yet created; ``RunPipeline.run`` creates it)
    """
    parent = os.environ.get("PGNSS_NOTEBOOK_OUT")
    base = Path(parent) if parent else Path(tempfile.mkdtemp(prefix="pgnss_nb_"))
    base.mkdir(parents=True, exist_ok=True)
    return base / name


def _fmt(v, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return fmt.format(v)


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A GitHub-flavoured markdown table from a header and rows of cell strings."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def comparison_table(methods: dict[str, dict], columns: Sequence[tuple[str, str, str]] = TABLE_COLUMNS,
                     sort_by: str | None = "h_mean_m") -> str:
    """The comparison table of a run (``metrics.json['methods']``) as markdown.

    Parameters
    ----------
    methods : method name -> its metrics entry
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
    rows = [[n] + [_fmt(methods[n].get(k), f) for k, _, f in columns] for n in names]
    return markdown_table(["method"] + [h for _, h, _ in columns], rows)


def fusion_table(fusion: dict) -> str:
    """The fusion section of a run (``metrics.json['fusion']``) as a two-column markdown table:
    odometry drift, city-model matches (accepted, errors, NEES against its 95 % band) per method."""
    od = fusion.get("odometry", {})
    rows = [["pseudorange mode", fusion.get("pseudorange_mode", "–")],
            ["LiDAR frames registered", _fmt(od.get("frames_registered"), "{}")],
            ["relative poses / epochs", f"{od.get('relative_poses', '–')} / {od.get('epochs', '–')}"],
            ["odometry distance (m)", _fmt(od.get("distance_m"), "{:.1f}")],
            ["odometry drift (% of distance, 3D / horizontal)",
             f"{_fmt(od.get('drift_pct_of_distance'), '{:.2f}')} / {_fmt(od.get('drift_h_pct_of_distance'), '{:.2f}')}"],
            ["relative translation error median / p95 (m)",
             f"{_fmt(od.get('rel_trans_err_median_m'), '{:.3f}')} / {_fmt(od.get('rel_trans_err_p95_m'), '{:.3f}')}"]]
    for name, m in fusion.get("matching", {}).items():
        if not isinstance(m, dict):
            continue
        band = m.get("nees_band_95")
        rows += [[f"{name}: matches accepted / attempted", f"{m.get('n_accepted', '–')} / {m.get('n_attempted', '–')}"],
                 [f"{name}: match H error mean / p95 (m)",
                  f"{_fmt(m.get('h_err_mean_m'), '{:.2f}')} / {_fmt(m.get('h_err_p95_m'), '{:.2f}')}"],
                 [f"{name}: match NEES mean (95 % band)",
                  f"{_fmt(m.get('nees_mean'), '{:.2f}')} ({band[0]:.2f}–{band[1]:.2f}, "
                  f"{'consistent' if m.get('nees_consistent') else 'not consistent'})" if band else
                  _fmt(m.get("nees_mean"), "{:.2f}")]]
    return markdown_table(["fusion", "value"], rows)


def nlos_scores_table(scores: dict[str, dict]) -> str:
    """Precision / recall blocks (``evaluation.nlos_metrics.nlos_scores``) side by side."""
    rows = [[name, _fmt(s.get("precision"), "{:.3f}"), _fmt(s.get("recall"), "{:.3f}"),
             s.get("n_flagged", "–"), s.get("n_true", "–"), s.get("n_evaluated", "–")]
            for name, s in scores.items()]
    return markdown_table(["detector", "precision", "recall", "flagged", "truly NLOS", "evaluated"], rows)


# --------------------------------------------------------------------------------------------
# the simulator's per-signal truth


@dataclass
class SignalTruth:
    """Per record: the simulator's state ('los', 'nlos_reflected', 'nlos_diffuse'; '' where
    the file has no row), true excess path (m, NaN where missing) and C/N0 (dB-Hz)."""

    state: np.ndarray
    excess_m: np.ndarray
    cn0_dbhz: np.ndarray

    @property
    def nlos(self) -> np.ndarray:
        """(n,) True where the signal is NLOS (reflected or diffuse); missing rows count LOS, as
        in ``evaluation.nlos_metrics.truth_labels``."""
        return (self.state != "los") & (self.state != "")


def read_signal_truth(satellites_csv: str | Path) -> dict[tuple[float, str], tuple[str, float, float]]:
    """The simulator's ``satellites.csv`` as (tow_s rounded to ms, sat) -> (state, excess_m,
    cn0_dbhz)."""
    out: dict[tuple[float, str], tuple[str, float, float]] = {}
    with open(satellites_csv) as f:
        for r in csv.DictReader(f):
            out[(round(float(r["tow_s"]), 3), r["sat"])] = (r["state"], float(r["excess_m"]),
                                                            float(r["cn0_dbhz"]))
    return out


def match_signal_truth(table: dict[tuple[float, str], tuple[str, float, float]],
                       co: CodeObservables) -> SignalTruth:
    """Per-record truth from a ``read_signal_truth`` table (records keyed by epoch time of week
    and satellite)."""
    tow = np.round(co.epoch_tow_s[co.epoch], 3)
    rows = [table.get((float(t), str(s)), ("", np.nan, np.nan)) for t, s in zip(tow, co.sat)]
    state = np.array([r[0] for r in rows], dtype="<U16")
    return SignalTruth(state, np.array([r[1] for r in rows], float), np.array([r[2] for r in rows], float))


def signal_truth(satellites_csv: str | Path, co: CodeObservables) -> SignalTruth:
    """``match_signal_truth(read_signal_truth(satellites_csv), co)``."""
    return match_signal_truth(read_signal_truth(satellites_csv), co)


# --------------------------------------------------------------------------------------------
# correction errors


@dataclass
class CorrectionErrors:
    """The mirror-image corrections against the true excess path, one entry per corrected record.

    Attributes
    ----------
    record : (m,) record indices into the code observables
    epoch, sat : (m,) epoch index and satellite id
    state : (m,) the simulator's true state of the signal
    true_excess_m : (m,) true excess path (0 for LOS; NaN where the simulator has no row)
    est_excess_m : (m,) the correction subtracted from the pseudorange
    """

    record: np.ndarray
    epoch: np.ndarray
    sat: np.ndarray
    state: np.ndarray
    true_excess_m: np.ndarray
    est_excess_m: np.ndarray

    @property
    def error_m(self) -> np.ndarray:
        """(m,) estimated minus true excess: what the correction adds to the pseudorange error
        (the residual NLOS error of the corrected pseudorange is ``-error_m``)."""
        return self.est_excess_m - self.true_excess_m

    def __len__(self) -> int:
        return int(self.record.size)

    def summary(self) -> dict[str, dict]:
        """Per true state ('all', 'nlos_reflected', 'nlos_diffuse', 'los'): count, mean / median /
        RMS error, median |error|, and the share of corrections within 1 m and 5 m of the truth
        (metres; NaN where a state has no corrections)."""
        out = {}
        groups = [("all", np.ones(len(self), bool))] + [
            (s, self.state == s) for s in ("nlos_reflected", "nlos_diffuse", "los")]
        for name, m in groups:
            e = self.error_m[m]
            e = e[np.isfinite(e)]
            if e.size == 0:
                out[name] = {"n": 0, **{k: float("nan") for k in ("mean_m", "median_m", "rms_m", "median_abs_m",
                                                                   "within_1m", "within_5m")}}
                continue
            out[name] = {"n": int(e.size), "mean_m": float(np.mean(e)), "median_m": float(np.median(e)),
                         "rms_m": float(np.sqrt(np.mean(e**2))), "median_abs_m": float(np.median(np.abs(e))),
                         "within_1m": float(np.mean(np.abs(e) <= 1.0)),
                         "within_5m": float(np.mean(np.abs(e) <= 5.0))}
        return out

    def summary_table(self) -> str:
        """``summary()`` as markdown."""
        rows = []
        for name, s in self.summary().items():
            if not s["n"]:
                continue
            rows.append([name, s["n"], f"{s['mean_m']:+.2f}", f"{s['median_m']:+.2f}", f"{s['rms_m']:.2f}",
                         f"{s['median_abs_m']:.2f}", f"{s['within_1m']:.0%}", f"{s['within_5m']:.0%}"])
        return markdown_table(["true state", "corrections", "mean err (m)", "median err (m)", "RMS (m)",
                               "median abs (m)", "within 1 m", "within 5 m"], rows)


def correction_errors_from_truth(action: np.ndarray, excess_m: np.ndarray, co: CodeObservables,
                                 truth: SignalTruth, only: np.ndarray | None = None) -> CorrectionErrors:
    """Corrections (records whose ``action`` is 'corrected') against per-record truth.

    Parameters
    ----------
    action, excess_m : (n,) per-record decision and correction (``PerceptionResult``)
    co : the code observables the records belong to
    truth : per-record simulator truth (``match_signal_truth``)
    only : (n,) optional mask of the records to consider
    """
    sel = np.asarray(action) == "corrected"
    if only is not None:
        sel &= np.asarray(only, bool)
    idx = np.nonzero(sel)[0]
    return CorrectionErrors(idx, co.epoch[idx], np.asarray(co.sat)[idx], truth.state[idx],
                            truth.excess_m[idx], np.asarray(excess_m, float)[idx])


def correction_errors(perception, satellites_csv: str | Path, co: CodeObservables,
                      evaluated_only: bool = True) -> CorrectionErrors:
    """The perception's mirror-image corrections against the simulator's true excess paths.

    Parameters
    ----------
    perception : ``perception.run.PerceptionResult`` (``RunPipeline.perception`` after a run)
    satellites_csv : the simulator's per-signal truth (``DatasetBundle.satellites_csv``)
    co : the rover code observables the perception decided for (``rover_observables``)
    evaluated_only : only the signals above the elevation mask (``perception.evaluated``), the
        ones the estimators use; False: every corrected record
    """
    return correction_errors_from_truth(perception.action, perception.excess_m, co,
                                        signal_truth(satellites_csv, co),
                                        perception.evaluated if evaluated_only else None)


def rover_observables(data) -> CodeObservables:
    """The rover's code observables of a run (recomputed from ``RunPipeline.data``, as the
    pipeline does: same observations, navigation and systems, so the records are the ones the
    perception's arrays are indexed by)."""
    from .gnss.observables import code_observables

    return code_observables(data.rover, data.nav, data.systems)


# --------------------------------------------------------------------------------------------
# NLOS detector thresholds


@dataclass
class DetectorInputs:
    """What the LiDAR NLOS decision of each perceived record depends on, so that the decision
    can be recomputed for other thresholds without re-running the perception.

    A record is flagged NLOS when ``el_rad < teb_el_rad - margin`` (below the highest top edge of
    a building at its azimuth, ``perception.skyplot.nlos_flags``) and, with C/N0 confirmation,
    ``deficit_db > cn0_deficit_db`` (``perception.cn0_model``).

    Attributes
    ----------
    n_records : number of records of the code observables
    record : (m,) indices of the records the perception saw (usable records of epochs with a
        LiDAR frame)
    el_rad : (m,) satellite elevation from the perceived antenna position
    teb_el_rad : (m,) highest top-edge elevation at the satellite's azimuth (-pi/2: no wall)
    deficit_db : (m,) C/N0 below the receiver's LOS envelope at that elevation (0 where no C/N0)
    """

    n_records: int
    record: np.ndarray
    el_rad: np.ndarray
    teb_el_rad: np.ndarray
    deficit_db: np.ndarray

    def flags(self, margin_deg: float | None = 0.0, cn0_deficit_db: float | None = 3.0) -> np.ndarray:
        """(n_records,) NLOS flags for these thresholds (``cn0_deficit_db`` None: geometry only;
        ``margin_deg`` None: C/N0 only, no top-edge test); records the perception did not see are
        False."""
        f = (np.ones(self.el_rad.size, bool) if margin_deg is None
             else self.el_rad < self.teb_el_rad - np.deg2rad(margin_deg))
        if cn0_deficit_db is not None:
            f &= self.deficit_db > cn0_deficit_db
        out = np.zeros(self.n_records, bool)
        out[self.record] = f
        return out


def view_records(co: CodeObservables, epoch: int) -> np.ndarray:
    """Record indices of an ``EpochView`` (the usable records of that epoch, in order)."""
    return np.nonzero((co.epoch == epoch) & co.usable)[0]


def cn0_envelope(co: CodeObservables, antenna_ecef_m: np.ndarray) -> Cn0Envelope:
    """The receiver's LOS C/N0 envelope as the perception fits it: elevations of every usable
    record with a C/N0, seen from a first-pass antenna position per epoch.

    Parameters
    ----------
    co : rover code observables
    antenna_ecef_m : (n_epochs, 3) antenna positions per epoch (the pipeline's first pass is
        ``RunPipeline.results['fgo_batch_raw'].ecef_m``)
    """
    ant = np.asarray(antenna_ecef_m, float)
    k = np.clip(co.epoch, 0, len(ant) - 1)
    sat = np.where(np.isfinite(co.sat_pos_ecef_m), co.sat_pos_ecef_m, 1e7)
    _, el = azimuth_elevation(ant[k], sat)
    ok = co.usable & np.isfinite(co.cn0_dbhz)
    return Cn0Envelope.fit(el[ok], co.cn0_dbhz[ok])


def detector_inputs(perception, co: CodeObservables, envelope: Cn0Envelope) -> DetectorInputs:
    """Per perceived record: elevation, top-edge elevation at its azimuth and C/N0 deficit,
    from the perception's epoch views (``PerceptionResult.views``: top edges, azimuths and
    elevations from the antenna position the decision used).

    Parameters
    ----------
    perception : ``perception.run.PerceptionResult``
    co : the code observables it decided for
    envelope : the LOS C/N0 envelope (``cn0_envelope``)
    """
    rec, el, teb, dfc = [], [], [], []
    for e in sorted(perception.views):
        v = perception.views[e]
        r = view_records(co, e)
        if r.size != len(v.sat) or np.any(np.asarray(co.sat)[r] != np.asarray(v.sat)):
            raise ValueError(f"epoch {e}: the view's satellites do not match the usable records")
        rec.append(r)
        el.append(np.asarray(v.el_rad, float))
        teb.append(v.edges.elevation_at(v.az_rad) if len(v.edges) else np.full(r.size, -np.pi / 2))
        dfc.append(envelope.deficit_db(v.el_rad, co.cn0_dbhz[r]))
    cat = (lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt))
    return DetectorInputs(int(co.pr_m.size), cat(rec, int), cat(el, float), cat(teb, float), cat(dfc, float))


@dataclass
class ThresholdSweep:
    """Precision and recall of the LiDAR NLOS detector over a grid of thresholds.

    Arrays are (n_margins, n_deficits); a deficit of None (geometry only) is stored as NaN in
    ``deficits_db``, a margin of None (C/N0 only) as NaN in ``margins_deg``. Precision is NaN
    where nothing is flagged, recall where nothing is NLOS.
    """

    margins_deg: np.ndarray
    deficits_db: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    n_flagged: np.ndarray
    true_positives: np.ndarray
    n_true: int
    n_evaluated: int

    @property
    def f1(self) -> np.ndarray:
        p, r = self.precision, self.recall
        with np.errstate(invalid="ignore", divide="ignore"):
            return 2 * p * r / (p + r)

    def rows(self) -> list[dict]:
        """One dict per (margin, deficit) pair."""
        out = []
        for i, m in enumerate(self.margins_deg):
            for j, d in enumerate(self.deficits_db):
                out.append({"margin_deg": None if np.isnan(m) else float(m),
                            "cn0_deficit_db": None if np.isnan(d) else float(d),
                            "precision": float(self.precision[i, j]), "recall": float(self.recall[i, j]),
                            "f1": float(self.f1[i, j]), "n_flagged": int(self.n_flagged[i, j]),
                            "true_positives": int(self.true_positives[i, j])})
        return out

    def table(self) -> str:
        """Markdown: one row per margin, precision / recall per deficit."""
        head = ["margin (deg)"] + [("geometry only" if np.isnan(d) else f"deficit {d:g} dB")
                                   for d in self.deficits_db]
        rows = [["C/N0 only" if np.isnan(m) else f"{m:g}"] + [f"{_fmt(self.precision[i, j], '{:.3f}')} / {_fmt(self.recall[i, j], '{:.3f}')}"
                              for j in range(self.deficits_db.size)]
                for i, m in enumerate(self.margins_deg)]
        return "precision / recall\n\n" + markdown_table(head, rows)


def threshold_sweep(inputs: DetectorInputs, truth_nlos: np.ndarray, evaluated: np.ndarray,
                    margins_deg: Sequence[float | None], deficits_db: Sequence[float | None]) -> ThresholdSweep:
    """Precision / recall of ``inputs.flags(margin, deficit)`` for every pair of thresholds.

    Parameters
    ----------
    inputs : the perceived records' decision inputs (``detector_inputs``)
    truth_nlos : (n_records,) true NLOS labels (``evaluation.nlos_metrics.truth_labels``)
    evaluated : (n_records,) the records scored (``PerceptionResult.evaluated``: above the mask)
    margins_deg : top-edge margins (``perception.margin_deg``; positive flags fewer signals;
        None: no top-edge test, the C/N0 deficit alone)
    deficits_db : C/N0 deficit thresholds (``perception.cn0_deficit_db``; None: geometry only)

    Returns
    -------
    ThresholdSweep
        NLOS is the positive class; the scores are those of ``nlos_metrics.nlos_scores``
    """
    ev = np.asarray(evaluated, bool)
    t = np.asarray(truth_nlos, bool)[ev]
    m_arr = np.array([np.nan if m is None else float(m) for m in margins_deg])
    d_arr = np.array([np.nan if d is None else float(d) for d in deficits_db])
    shape = (m_arr.size, d_arr.size)
    nf, tp = np.zeros(shape, int), np.zeros(shape, int)
    for i, m in enumerate(m_arr):
        for j, d in enumerate(d_arr):
            f = inputs.flags(None if np.isnan(m) else float(m), None if np.isnan(d) else float(d))[ev]
            nf[i, j], tp[i, j] = int(f.sum()), int(np.sum(f & t))
    n_true = int(t.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        prec = np.where(nf > 0, tp / np.maximum(nf, 1), np.nan)
        rec = np.where(n_true > 0, tp / max(n_true, 1), np.nan) * np.ones(shape)
    return ThresholdSweep(m_arr, d_arr, prec, rec, nf, tp, n_true, int(ev.sum()))


def miss_reasons(inputs: DetectorInputs, truth_nlos: np.ndarray, evaluated: np.ndarray,
                 margin_deg: float | None = 0.0, cn0_deficit_db: float | None = 3.0) -> dict[str, int]:
    """Why truly NLOS records were not flagged at these thresholds.

    Returns
    -------
    dict
        'truly_nlos' (evaluated), 'missed', and the missed split into 'not_perceived' (no LiDAR
        view of the epoch), 'no_top_edge' (no detected wall at the satellite's azimuth),
        'above_top_edge' (a wall, but the satellite is above its top edge minus the margin) and
        'cn0_not_confirming' (below the edge, C/N0 deficit under the threshold)
    """
    ev = np.asarray(evaluated, bool)
    t = np.asarray(truth_nlos, bool) & ev
    missed = t & ~inputs.flags(margin_deg, cn0_deficit_db)
    seen = np.zeros(inputs.n_records, bool)
    seen[inputs.record] = True
    m = missed[inputs.record]
    no_edge = inputs.teb_el_rad <= -np.pi / 2 + 1e-12
    below = (np.ones(m.size, bool) if margin_deg is None
             else inputs.el_rad < inputs.teb_el_rad - np.deg2rad(margin_deg))
    geo_missed = ~below & m
    return {"truly_nlos": int(t.sum()), "missed": int(missed.sum()),
            "not_perceived": int(np.sum(missed & ~seen)),
            "no_top_edge": int(np.sum(geo_missed & no_edge)),
            "above_top_edge": int(np.sum(geo_missed & ~no_edge)),
            "cn0_not_confirming": int(np.sum(m & below))}


def combined_scores(lidar_nlos: np.ndarray, city_nlos: np.ndarray, truth_nlos: np.ndarray,
                    evaluated: np.ndarray) -> dict[str, dict]:
    """Precision / recall of the LiDAR detector, the city-model ray casting, and both combined
    (flagged by both, by either), over the same records.

    Parameters
    ----------
    lidar_nlos, city_nlos, truth_nlos, evaluated : (n_records,) booleans

    Returns
    -------
    dict
        name -> ``evaluation.nlos_metrics.nlos_scores`` block
    """
    from .evaluation.nlos_metrics import nlos_scores

    a, b = np.asarray(lidar_nlos, bool), np.asarray(city_nlos, bool)
    ev = np.asarray(evaluated, bool)
    return {"LiDAR top edges (+ C/N0)": nlos_scores(a, truth_nlos, ev),
            "city-model ray casting": nlos_scores(b, truth_nlos, ev),
            "both (AND)": nlos_scores(a & b, truth_nlos, ev),
            "either (OR)": nlos_scores(a | b, truth_nlos, ev)}


def busiest_epochs(perception, n: int = 3) -> list[int]:
    """The ``n`` epochs with the most NLOS decisions (ties: earliest), in time order; the
    pipeline's report picks its skyplots the same way."""
    views = perception.views
    order = sorted(views, key=lambda e: (-int(np.sum(views[e].action != "los")), e))
    return sorted(order[:n])


def skyplots(perception, co: CodeObservables, truth_nlos: np.ndarray | None, out_dir: str | Path,
             epochs: Sequence[int], name: str = "") -> list[Path]:
    """``evaluation.plots.skyplot`` of the given epochs' views, truly NLOS signals ringed; the
    PNG files go to ``out_dir``. Returns their paths."""
    from .evaluation.plots import skyplot

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for e in epochs:
        v = perception.views[e]
        tn = None if truth_nlos is None else np.asarray(truth_nlos, bool)[view_records(co, e)]
        n_nlos = int(np.sum(v.action != "los"))
        paths.append(skyplot(v, out / f"skyplot_epoch{e:04d}.png",
                             f"{name + ': ' if name else ''}epoch {e}, {n_nlos} NLOS decisions", tn))
    return paths


# --------------------------------------------------------------------------------------------
# figures (matplotlib Figure objects, no pyplot state; the notebook displays them)


def _figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def plot_correction_errors(ce: CorrectionErrors, title: str = ""):
    """Left: estimated against true excess path per corrected signal, by true state; right:
    histogram of the error (estimated - true). Returns a ``matplotlib.figure.Figure``."""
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
            ax1.plot(np.nan_to_num(ce.true_excess_m[m]), ce.est_excess_m[m], mk, color=c, ms=5, label=f"{lab} ({m.sum()})")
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
    ax2.set_xlabel("correction error: estimated - true excess (m, clipped at the 98th pct)")
    ax2.set_ylabel("signals")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(title or f"Mirror-image corrections against the truth ({len(ce)} corrected signals)")
    return fig


def plot_threshold_sweep(sweep: ThresholdSweep, others: dict[str, dict] | None = None,
                         chosen: tuple[float, float | None] | None = None, title: str = ""):
    """Precision-recall of the LiDAR detector: one curve per C/N0 deficit threshold (points along
    it: the top-edge margins, labelled), other detectors' scores (name -> ``nlos_scores``
    block) as stars, the configured thresholds ringed. Returns a ``matplotlib.figure.Figure``."""
    fig = _figure((7.5, 6))
    ax = fig.subplots()
    cmap = __import__("matplotlib").colormaps["viridis"]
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
        m0, d0 = chosen
        i = np.nonzero(np.isclose(sweep.margins_deg, m0))[0]
        j = np.nonzero(np.isnan(sweep.deficits_db) if d0 is None else np.isclose(sweep.deficits_db, d0))[0]
        if i.size and j.size:
            ax.plot(sweep.recall[i[0], j[0]], sweep.precision[i[0], j[0]], "o", ms=14, mfc="none", mec="r",
                    mew=1.5, label="configured thresholds")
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
    ax.set_title(title or "LiDAR NLOS detector: precision-recall over thresholds "
                 "(labels: top-edge margin)")
    return fig


__all__ = [
    "TABLE_COLUMNS", "METHOD_NOTES", "notebook_run_dir", "markdown_table", "comparison_table", "fusion_table",
    "nlos_scores_table", "SignalTruth", "read_signal_truth", "match_signal_truth", "signal_truth",
    "CorrectionErrors", "correction_errors_from_truth", "correction_errors", "rover_observables",
    "DetectorInputs", "view_records", "cn0_envelope", "detector_inputs", "ThresholdSweep", "threshold_sweep",
    "miss_reasons", "combined_scores", "busiest_epochs", "skyplots", "NLOS_EPOCH_COLUMNS",
    "plot_correction_errors", "plot_threshold_sweep",
]


# --------------------------------------------------------------------------------------------
# estimator comparisons: latency, graph variants on one loaded data set (lag sweep, kernels)

from typing import TYPE_CHECKING  # noqa: E402

if TYPE_CHECKING:  # annotations only (the estimators import GTSAM: loaded when first used)
    from .estimators.settings import GraphSettings
    from .evaluation.metrics import MatchedErrors
    from .frames import EnuFrame


def method_errors(result, truth) -> "MatchedErrors":
    """A method's errors against the truth, matched as the run's ``metrics.json`` does.

    Parameters
    ----------
    result : ``pipeline.MethodResult`` (``RunPipeline.results[name]``)
    truth : ``evaluation.trajectory_io.Trajectory`` (``RunPipeline.data.truth``)

    Returns
    -------
    evaluation.metrics.MatchedErrors
    """
    from .evaluation.metrics import match
    from .evaluation.trajectory_io import Trajectory

    return match(Trajectory(result.t_s, result.ecef_m, result.available), truth)


def latency_summary(result) -> dict[str, float]:
    """Per-epoch processing time of an online estimator (``MethodResult.latency_s``), in ms:
    'p50_ms', 'p95_ms', 'max_ms', 'mean_ms' and 'n' (epochs with a latency); NaN (n = 0) for
    offline methods, which have none."""
    lat = getattr(result, "latency_s", None)
    lat = np.zeros(0) if lat is None else np.asarray(lat, float)
    lat = lat[np.isfinite(lat)] * 1e3
    if lat.size == 0:
        return {"p50_ms": float("nan"), "p95_ms": float("nan"), "max_ms": float("nan"),
                "mean_ms": float("nan"), "n": 0}
    return {"p50_ms": float(np.median(lat)), "p95_ms": float(np.percentile(lat, 95)),
            "max_ms": float(np.max(lat)), "mean_ms": float(np.mean(lat)), "n": int(lat.size)}


def latency_table(results: dict, names: Sequence[str] | None = None) -> str:
    """Per-epoch latency of each method (``latency_summary``) and its total runtime, markdown;
    methods without per-epoch latencies (snapshot and batch solutions) show "–"."""
    rows = []
    for n in names if names is not None else list(results):
        r = results[n]
        s = latency_summary(r)
        rows.append([n, _fmt(s["p50_ms"], "{:.1f}"), _fmt(s["p95_ms"], "{:.1f}"), _fmt(s["max_ms"], "{:.1f}"),
                     _fmt(float(r.runtime_s), "{:.2f}"), "online" if s["n"] else "offline / snapshot"])
    return markdown_table(["method", "latency p50 (ms)", "latency p95 (ms)", "latency max (ms)", "runtime (s)",
                           "kind"], rows)


def paired_comparison(a: "MatchedErrors", b: "MatchedErrors", t_from_s: float | None = None) -> dict[str, float]:
    """Horizontal errors of two methods on the evaluation epochs where both have a solution
    (and, with ``t_from_s``, whose GPS time is at least ``t_from_s``).

    Returns
    -------
    dict
        'n' (common epochs), 'a_mean_m', 'b_mean_m', 'a_p95_m', 'b_p95_m', 'mean_diff_m'
        (b - a: positive when ``a`` is better), 'ratio' (b_mean / a_mean), 'a_better_share'
        (share of the common epochs where ``a``'s error is smaller)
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


@dataclass
class GraphInputs:
    """What the pipeline's GNSS-only graph methods (``fgo_batch``, ``fgo_fixed_lag``) solve, so
    that variants of their settings can be solved again without re-running the pipeline.

    Attributes
    ----------
    epochs : the GNSS epochs (``gnss.epochs.GnssEpoch``), with the LiDAR perception's NLOS
        corrections applied when the run had them
    settings : the run's ``GraphSettings`` (variants are ``model_copy`` updates of it)
    frame : local ENU frame;  lever_arm_m : (3,) antenna in the body frame
    systems : constellations with a receiver clock (the WLS solution's)
    truth : the data set's truth (``Trajectory``) or None
    corrected : True when the epochs carry the perception's corrections
    """

    epochs: list
    settings: "GraphSettings"
    frame: "EnuFrame"
    lever_arm_m: np.ndarray
    systems: list[str]
    truth: object | None = None
    corrected: bool = False


def graph_inputs(pipe) -> GraphInputs:
    """The GNSS-only graph problem of a finished run (``RunPipeline`` after ``run()``).

    The pipeline does not keep its epochs, so they are rebuilt from what it does keep, exactly
    as it built them: the rover's code observables (``pipe.observables``), the WLS snapshot
    solution (re-solved: a few ms), ``RunPipeline._epochs`` (base corrections in
    double-difference mode), then the perception's per-record corrections
    (``pipe.perception.excess_m`` / ``extra_var_m2``) when the run had a perception (it runs
    only when ``fgo_batch``, ``fgo_fixed_lag`` or ``wls_nc`` is among the methods). Solving
    them with the run's settings reproduces the run's ``fgo_batch`` / ``fgo_fixed_lag``.
    """
    from .estimators.settings import PseudorangeMode
    from .gnss.epochs import apply_corrections
    from .gnss.observables import code_observables
    from .gnss.spp import Method as SppMethod
    from .gnss.spp import SppConfig, solve_snapshot

    data, cfg = pipe.data, pipe.cfg
    rc = pipe.observables
    s = cfg.snapshot
    scfg = SppConfig.for_method(SppMethod.WLS, elev_mask_deg=s.elev_mask_deg, cn0_mask_dbhz=s.cn0_mask_dbhz,
                                sigma0_m=s.sigma0_m)
    wls = solve_snapshot(rc, scfg, data.nav, x0_ecef_m=data.rover.header.approx_pos_ecef_m, method="wls")
    bc = None
    if cfg.graph.pseudorange_mode == PseudorangeMode.DOUBLE_DIFFERENCE and data.base is not None:
        bc = code_observables(data.base, data.nav, data.systems)
    epochs = pipe._epochs(rc, bc, wls, data)
    perc = getattr(pipe, "perception", None)
    if perc is not None:
        epochs = apply_corrections(epochs, perc.excess_m, perc.extra_var_m2)
    return GraphInputs(epochs, cfg.graph, pipe.frame, np.asarray(data.lever_arm_m, float),
                       list(wls.clock_systems), data.truth, perc is not None)


@dataclass
class Variant:
    """One estimator solve of a sweep or an ablation.

    Attributes
    ----------
    label : row label;  method : 'fgo_batch', 'fgo_fixed_lag' or 'fusion_batch'
    settings : the graph settings solved with
    result : ``pipeline.MethodResult`` (a fixed-lag one has its zero-delay output in
        ``filter_result``)
    stats, filter_stats : ``ErrorStats`` against the truth (None without truth / filter output)
    errors : ``MatchedErrors`` (None without truth)
    """

    label: str
    method: str
    settings: "GraphSettings"
    result: object
    stats: object | None = None
    errors: object | None = None
    filter_stats: object | None = None

    @property
    def latency(self) -> dict[str, float]:
        """``latency_summary`` of the result (NaN for a batch solve)."""
        return latency_summary(self.result)


def _variant(label: str, method: str, settings, result, truth) -> Variant:
    from .evaluation.metrics import error_stats

    v = Variant(label, method, settings, result)
    if truth is not None:
        v.errors = method_errors(result, truth)
        v.stats = error_stats(v.errors)
        if getattr(result, "filter_result", None) is not None:
            v.filter_stats = error_stats(method_errors(result.filter_result, truth))
    return v


def solve_graph(inputs: GraphInputs, method: str = "fgo_batch", label: str = "", **updates) -> Variant:
    """Solve the GNSS-only graph of ``inputs`` with the run's settings updated by ``updates``
    (``GraphSettings`` fields, e.g. ``lag_s=5`` or ``pseudorange_robust=RobustSettings(...)``).

    Parameters
    ----------
    inputs : ``graph_inputs(pipe)`` (or built by hand)
    method : 'fgo_batch' (``estimators.batch.solve_batch``) or 'fgo_fixed_lag'
        (``estimators.fixed_lag.run_fixed_lag``: the epochs streamed through the iSAM2 smoother)
    label : row label (default: the method)

    Returns
    -------
    Variant
        with the result as the pipeline reports it (``pipeline._graph_result``: in undifferenced
        mode the time tags are corrected by the receiver clock) and its errors against
        ``inputs.truth``
    """
    from .estimators.batch import solve_batch
    from .estimators.fixed_lag import run_fixed_lag
    from .pipeline import _graph_result

    g = inputs.settings.model_copy(update=updates) if updates else inputs.settings
    if method == "fgo_batch":
        est = solve_batch(inputs.epochs, g, inputs.frame, inputs.lever_arm_m, inputs.systems, method=method)
    elif method == "fgo_fixed_lag":
        est = run_fixed_lag(inputs.epochs, g, inputs.frame, inputs.lever_arm_m, inputs.systems, method=method)
    else:
        raise ValueError(f"method must be 'fgo_batch' or 'fgo_fixed_lag', got {method!r}")
    res = _graph_result(method, est, g.pseudorange_mode, inputs.epochs)
    return _variant(label or method, method, g, res, inputs.truth)


@dataclass
class LagSweep:
    """``fgo_fixed_lag`` over window lengths, with ``fgo_batch`` as the lag -> infinity limit.

    Attributes
    ----------
    lags_s : (m,) the lags;  fixed_lag : one ``Variant`` per lag;  batch : the batch solve
    """

    lags_s: np.ndarray
    fixed_lag: list[Variant]
    batch: Variant

    def table(self) -> str:
        """Markdown: per lag, the smoothed (each state as it leaves the window) and the zero-delay
        (filter) horizontal errors and the per-epoch latency; the batch last."""
        rows = []
        for lag, v in zip(self.lags_s, self.fixed_lag):
            st, fs, la = v.stats, v.filter_stats, v.latency
            rows.append([f"{lag:g}", _fmt(st.h_mean_m, "{:.2f}"), _fmt(st.h_p95_m, "{:.2f}"),
                         _fmt(st.h_max_m, "{:.2f}"), _fmt(fs.h_mean_m if fs else None, "{:.2f}"),
                         _fmt(fs.h_p95_m if fs else None, "{:.2f}"), _fmt(la["p50_ms"], "{:.1f}"),
                         _fmt(la["p95_ms"], "{:.1f}"), _fmt(float(v.result.runtime_s), "{:.2f}")])
        b = self.batch.stats
        rows.append(["batch (∞)", _fmt(b.h_mean_m, "{:.2f}"), _fmt(b.h_p95_m, "{:.2f}"), _fmt(b.h_max_m, "{:.2f}"),
                     "–", "–", "–", "–", _fmt(float(self.batch.result.runtime_s), "{:.2f}")])
        return markdown_table(["lag (s)", "H mean (m)", "H p95 (m)", "H max (m)", "filter H mean (m)",
                               "filter H p95 (m)", "latency p50 (ms)", "latency p95 (ms)", "runtime (s)"], rows)


def lag_sweep(inputs: GraphInputs, lags_s: Sequence[float]) -> LagSweep:
    """``fgo_fixed_lag`` on the same epochs for each ``graph.lag_s`` in ``lags_s`` (one
    ``solve_graph`` each, nothing else changed), and ``fgo_batch`` once as the reference.

    Needs ``inputs.truth`` (the table and the figure are errors against it).
    """
    if inputs.truth is None:
        raise ValueError("lag_sweep needs the truth (inputs.truth)")
    lags = np.asarray([float(x) for x in lags_s])
    fl = [solve_graph(inputs, "fgo_fixed_lag", f"lag {lag:g} s", lag_s=float(lag)) for lag in lags]
    return LagSweep(lags, fl, solve_graph(inputs, "fgo_batch", "batch"))


#: Kernels of the robust-kernel ablation: (kernel, k); k is on the whitened error (sigmas; for
#: DCS GTSAM's Phi, a threshold on the squared whitened error).
ABLATION_KERNELS: tuple[tuple[str, float], ...] = (
    ("none", 1.0), ("huber", 1.345), ("huber", 3.0), ("cauchy", 1.0), ("cauchy", 2.0), ("cauchy", 4.0),
    ("dcs", 1.0), ("dcs", 4.0))


def kernel_label(kernel: str, k: float) -> str:
    """'none' or '<kernel> k=<k>' (``kernel``: a name or a ``factors.robust.Kernel``)."""
    name = str(getattr(kernel, "value", kernel))
    return "none" if name == "none" else f"{name} k={k:g}"


def kernel_ablation(inputs: GraphInputs, kernels: Sequence[tuple[str, float]] = ABLATION_KERNELS,
                    factor: str = "pseudorange_robust", method: str = "fgo_batch") -> list[Variant]:
    """The graph re-solved with each robust kernel on one factor type.

    Parameters
    ----------
    inputs : ``graph_inputs(pipe)``
    kernels : (kernel name of ``factors.robust.Kernel``, k) per variant
    factor : the ``GraphSettings`` field to vary: 'pseudorange_robust' (pseudorange, or single
        differences in double-difference mode) or 'doppler_robust'
    method : 'fgo_batch' or 'fgo_fixed_lag'
    """
    from .estimators.settings import RobustSettings

    if factor not in ("pseudorange_robust", "doppler_robust"):
        raise ValueError(f"factor must be 'pseudorange_robust' or 'doppler_robust', got {factor!r}")
    return [solve_graph(inputs, method, kernel_label(kn, k), **{factor: RobustSettings(kernel=kn, k=k)})
            for kn, k in kernels]


@dataclass
class FusionInputs:
    """The ``fusion_batch`` problem of a finished run with its city-model matches held fixed.

    Attributes
    ----------
    gate : a fresh ``fusion.estimators.NlosGate`` over the run's fusion epochs (same corrections
        and ray-casting mode)
    frontend : the run's ``LidarFrontEnd`` (odometry, scans, city model)
    priors : epoch -> ``PriorMatch``: the final matches of the run's ``fusion_batch``
    initial : ``TrajectoryEstimate`` the solve starts from (the run's ``fusion_fixed_lag``, as
        the pipeline starts its batch)
    nlos_from : (n, 3) antenna ECEF positions the NLOS ray casting is done from (the run's
        ``fusion_batch``)
    settings : graph settings in the fusion's pseudorange mode
    frame, lever_arm_m, systems, truth : as in ``GraphInputs``
    """

    gate: object
    frontend: object
    priors: dict
    initial: object
    nlos_from: np.ndarray
    settings: "GraphSettings"
    frame: "EnuFrame"
    lever_arm_m: np.ndarray
    systems: list[str]
    truth: object | None = None


def _estimate_from_result(r, frame, lever_arm_m: np.ndarray):
    """A ``TrajectoryEstimate`` from a ``MethodResult`` with attitudes (poses, velocity by finite
    differences), to initialise a batch solve."""
    from scipy.spatial.transform import Rotation

    from .estimators.result import TrajectoryEstimate

    n = r.t_s.size
    pos = np.full((n, 3), np.nan)
    ok = r.available & np.isfinite(r.quat_xyzw).all(axis=1)
    if np.any(ok):
        R = Rotation.from_quat(r.quat_xyzw[ok]).as_matrix()
        pos[ok] = frame.to_enu(r.ecef_m[ok]) - np.einsum("nij,j->ni", R, lever_arm_m)
    vel = np.gradient(pos, r.t_s, axis=0) if n > 1 else np.zeros((n, 3))
    return TrajectoryEstimate(r.t_s.copy(), pos, r.quat_xyzw.copy(), vel, r.ecef_m.copy(), None, {},
                              ok.copy(), np.full(n, np.nan), r.name)


def fusion_inputs(pipe) -> FusionInputs:
    """The fusion problem of a run that had ``fusion_fixed_lag`` and ``fusion_batch``
    (``pipe.fusion``: front end, gate, matches). Re-solving it is one batch solve (no matching:
    the matches stay those of the run's final batch pass), so the kernel of the city-model
    priors or of the GNSS factors can be varied cheaply."""
    from .estimators.settings import PseudorangeMode
    from .fusion.estimators import NlosGate

    fu = pipe.fusion
    if not fu or "fusion_batch" not in fu["priors"] or "fusion_fixed_lag" not in pipe.results:
        raise ValueError("the run needs fusion_fixed_lag and fusion_batch")
    g0 = fu["gate"]
    fe = fu["frontend"]
    gate = NlosGate(g0.base, g0.excess, g0.var, fe, pipe.frame, g0.mode)
    settings = pipe.cfg.graph.model_copy(update={"pseudorange_mode": PseudorangeMode(fu["mode"])})
    lever = np.asarray(pipe.data.lever_arm_m, float)
    systems = graph_inputs(pipe).systems
    return FusionInputs(gate, fe, dict(fu["priors"]["fusion_batch"]),
                        _estimate_from_result(pipe.results["fusion_fixed_lag"], pipe.frame, lever),
                        pipe.results["fusion_batch"].ecef_m.copy(), settings, pipe.frame, lever, systems,
                        pipe.data.truth)


def solve_fusion(inputs: FusionInputs, label: str = "fusion_batch", prior_kernel: tuple[str, float] | None = None,
                 **updates) -> Variant:
    """One batch solve of the fusion graph (GNSS, LiDAR odometry, the fixed city-model priors).

    Parameters
    ----------
    inputs : ``fusion_inputs(pipe)``
    prior_kernel : (kernel, k) of the city-model priors (None: the run's ``fusion.prior_robust``)
    updates : ``GraphSettings`` fields to change (e.g. ``pseudorange_robust``)
    """
    import copy

    from .estimators.batch import solve_batch
    from .fusion.estimators import _extra_factory
    from .pipeline import _graph_result

    fe = inputs.frontend
    if prior_kernel is not None:
        fe = copy.copy(fe)  # shares scans, odometry and model; only the kernel differs
        fe.prior_kernel = (getattr(prior_kernel[0], "value", prior_kernel[0]), float(prior_kernel[1]))
    g = inputs.settings.model_copy(update=updates) if updates else inputs.settings
    epochs = inputs.gate.epochs_at(inputs.nlos_from)
    est = solve_batch(epochs, g, inputs.frame, inputs.lever_arm_m, inputs.systems, "fusion_batch",
                      extra=_extra_factory(fe, inputs.priors), initial=inputs.initial)
    res = _graph_result("fusion_batch", est, g.pseudorange_mode, epochs)
    return _variant(label, "fusion_batch", g, res, inputs.truth)


def variants_table(variants: Sequence[Variant], first: str = "variant") -> str:
    """Errors (and latency when online) of solved variants, markdown, in the given order."""
    rows = []
    for v in variants:
        st, la = v.stats, v.latency
        get = (lambda k: getattr(st, k)) if st is not None else (lambda k: None)
        rows.append([v.label, _fmt(get("h_mean_m"), "{:.2f}"), _fmt(get("h_rms_m"), "{:.2f}"),
                     _fmt(get("h_p95_m"), "{:.2f}"), _fmt(get("h_max_m"), "{:.2f}"), _fmt(get("v_rms_m"), "{:.2f}"),
                     _fmt(get("availability"), "{:.1%}"), _fmt(la["p95_ms"], "{:.1f}"),
                     _fmt(float(v.result.runtime_s), "{:.2f}")])
    return markdown_table([first, "H mean (m)", "H RMS (m)", "H p95 (m)", "H max (m)", "V RMS (m)", "availability",
                           "latency p95 (ms)", "runtime (s)"], rows)


def plot_latency(results: dict, names: Sequence[str], title: str = ""):
    """Per-epoch processing time (``MethodResult.latency_s``) of online estimators over time
    (log scale). Returns a ``matplotlib.figure.Figure``."""
    from .evaluation.plots import COLORS

    fig = _figure((10, 3.8))
    ax = fig.subplots()
    t0 = min(float(results[n].t_s[0]) for n in names)
    for n in names:
        r = results[n]
        if r.latency_s is None or not np.isfinite(r.latency_s).any():
            continue
        ax.plot(r.t_s - t0, np.asarray(r.latency_s) * 1e3, "o-", ms=3, lw=1, color=COLORS.get(n),
                label=f"{n} (p95 {latency_summary(r)['p95_ms']:.0f} ms)")
    ax.set_yscale("log")
    ax.set_xlabel("time since start (s)")
    ax.set_ylabel("processing time of the epoch (ms)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title or "Per-epoch latency")
    return fig


def plot_lag_sweep(sweep: LagSweep, title: str = ""):
    """Left: mean and 95th-percentile horizontal error of ``fgo_fixed_lag`` against the lag
    (smoothed and zero-delay outputs), the batch as horizontal lines; right: per-epoch latency
    p50 / p95 against the lag. Returns a ``matplotlib.figure.Figure``."""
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
    fig.suptitle(title or "fgo_fixed_lag over the window length")
    return fig


def plot_kernel_ablation(groups: dict[str, Sequence[Variant]], title: str = ""):
    """Bar plot of a robust-kernel ablation: one panel per group (name -> variants), mean
    horizontal error as bars and the 95th percentile as markers. Returns a
    ``matplotlib.figure.Figure``."""
    fig = _figure((4.2 * len(groups) + 1, 4.2))
    axes = np.atleast_1d(fig.subplots(1, len(groups)))
    for ax, (name, vs) in zip(axes, groups.items()):
        x = np.arange(len(vs))
        mean = [v.stats.h_mean_m for v in vs]
        p95 = [v.stats.h_p95_m for v in vs]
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


__all__ += [
    "method_errors", "latency_summary", "latency_table", "paired_comparison", "GraphInputs", "graph_inputs",
    "Variant", "solve_graph", "LagSweep", "lag_sweep", "ABLATION_KERNELS", "kernel_label", "kernel_ablation",
    "FusionInputs", "fusion_inputs", "solve_fusion", "variants_table", "plot_latency", "plot_lag_sweep",
    "plot_kernel_ablation",
]
