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
