"""The LiDAR NLOS detector recomputed for other thresholds: inputs, threshold sweep, misses.

The navigator decides each epoch causally, at its *predicted* pose (``navigation.nlos``): a
signal is under a LiDAR top edge when ``el < teb(az) - perception.margin_deg`` (the highest top
edge of the detected walls at its azimuth, Wen et al. eq. 3) and the flag stands only when the
signal's C/N0 is more than ``perception.cn0_deficit_db`` below the receiver's LOS envelope, learnt
online from the signals before it. Every quantity of that test is in the navigator's records
(``EpochRecord.decisions``: ``el_rad``, ``az_rad``, ``edges``, ``cn0_deficit_db`` at decision
time), so the decisions can be recomputed for any thresholds *at the run's predictions* without
running anything again (:class:`DetectorInputs`). With the configured thresholds the recomputed
flags are the run's own ``nlos`` when the city model does not complete the LiDAR
(``perception.city_model_nlos: false``: with it, model-blocked signals are candidates too, which
no LiDAR threshold changes). A navigator re-run with other thresholds decides at slightly other
predictions (its corrections move its estimates), so it agrees with the recomputation on nearly,
not exactly, every signal (:func:`flag_agreement`).

Records are those of the rover's code observables (``LoadedDataset.gnss().rover``); maths only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..evaluation.nlos_metrics import nlos_scores
from ..gnss.observables import CodeObservables
from .tables import format_value, markdown_table

#: top-edge elevation where no wall spans the azimuth (``TopEdges.elevation_at``)
NO_EDGE_RAD = -np.pi / 2


@dataclass
class DetectorInputs:
    """What the LiDAR NLOS decision of each decided record depends on.

    Attributes
    ----------
    n_records : number of records of the code observables
    record : (m,) indices of the records the navigator decided (every record of each epoch it
        processed: above the elevation mask, usable)
    epoch : (m,) the navigator's epoch number ``k`` of each
    el_rad : (m,) satellite elevation from the predicted antenna, radians
    teb_el_rad : (m,) highest top-edge elevation at the satellite's azimuth, radians
        (:data:`NO_EDGE_RAD` where no wall spans it, or no fresh walls at all)
    deficit_db : (m,) C/N0 below the online LOS envelope at decision time, dB (0 where no C/N0)
    """

    n_records: int
    record: np.ndarray
    epoch: np.ndarray
    el_rad: np.ndarray
    teb_el_rad: np.ndarray
    deficit_db: np.ndarray

    def below_edge(self, margin_deg: float | None = 0.0) -> np.ndarray:
        """(m,) under the top edge minus ``margin_deg`` (positive: fewer flags); None: no
        top-edge test (all True)."""
        if margin_deg is None:
            return np.ones(self.el_rad.size, bool)
        return self.el_rad < self.teb_el_rad - np.deg2rad(margin_deg)

    def flags(self, margin_deg: float | None = 0.0, cn0_deficit_db: float | None = 3.0) -> np.ndarray:
        """(n_records,) NLOS flags for these thresholds.

        ``margin_deg`` None: C/N0 only, no top-edge test; ``cn0_deficit_db`` None: geometry only.
        Records the navigator did not decide are False.
        """
        f = self.below_edge(margin_deg)
        if cn0_deficit_db is not None:
            f = f & (self.deficit_db > cn0_deficit_db)
        out = np.zeros(self.n_records, bool)
        out[self.record] = f
        return out


def detector_inputs(records, co: CodeObservables) -> DetectorInputs:
    """Per decided record: elevation, top-edge elevation at its azimuth and C/N0 deficit, as the
    navigator had them when it decided.

    Parameters
    ----------
    records : a navigator's ``records`` (``EpochRecord``: ``k`` and ``decisions``; records
        without decisions, such as epochs before the first fix, are skipped)
    co : the code observables the decisions index (``ds.gnss().rover``)

    Raises
    ------
    ValueError
        when an epoch's decisions do not match the records they index (other satellites, or
        indices beyond the observables)
    """
    n = int(co.pr_m.size)
    sats = np.asarray(co.sat)
    rec, ep, el, teb, dfc = [], [], [], [], []
    for r in records:
        d = r.decisions
        if d is None or np.asarray(d.rec_index).size == 0:
            continue
        i = np.asarray(d.rec_index, int)
        if (i.size != len(d.sat) or i.min() < 0 or i.max() >= n
                or np.any(sats[np.clip(i, 0, n - 1)] != np.asarray(d.sat))):
            raise ValueError(f"epoch {r.k}: the decisions' satellites do not match the records they index")
        rec.append(i)
        ep.append(np.full(i.size, int(r.k)))
        el.append(np.asarray(d.el_rad, float))
        e = d.edges
        teb.append(e.elevation_at(d.az_rad) if e is not None and len(e) else np.full(i.size, NO_EDGE_RAD))
        dfc.append(np.asarray(d.cn0_deficit_db, float))

    def cat(xs, dt):
        return np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt)

    return DetectorInputs(n, cat(rec, int), cat(ep, int), cat(el, float), cat(teb, float), cat(dfc, float))


@dataclass
class ThresholdSweep:
    """Precision and recall of the LiDAR NLOS detector over a grid of thresholds.

    Arrays are (n_margins, n_deficits); a deficit of None (geometry only) is stored as NaN in
    ``deficits_db``, a margin of None (C/N0 only) as NaN in ``margins_deg``. Precision is NaN
    where nothing is flagged, recall where nothing is NLOS. NLOS is the positive class.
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

    def index(self, margin_deg: float | None, cn0_deficit_db: float | None) -> tuple[int, int]:
        """(i, j) of a pair of thresholds of the grid (ValueError when it is not on it)."""
        i = np.nonzero(np.isnan(self.margins_deg) if margin_deg is None
                       else np.isclose(self.margins_deg, margin_deg))[0]
        j = np.nonzero(np.isnan(self.deficits_db) if cn0_deficit_db is None
                       else np.isclose(self.deficits_db, cn0_deficit_db))[0]
        if not (i.size and j.size):
            raise ValueError(f"({margin_deg}, {cn0_deficit_db}) is not on the sweep's grid")
        return int(i[0]), int(j[0])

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
        """Markdown: one row per margin, "precision / recall" per deficit."""
        head = ["margin (deg)"] + [("geometry only" if np.isnan(d) else f"deficit {d:g} dB")
                                   for d in self.deficits_db]
        rows = []
        for i, m in enumerate(self.margins_deg):
            cells = [f"{format_value(self.precision[i, j], '{:.3f}')} / {format_value(self.recall[i, j], '{:.3f}')}"
                     for j in range(self.deficits_db.size)]
            rows.append(["C/N0 only" if np.isnan(m) else f"{m:g}"] + cells)
        return "precision / recall\n\n" + markdown_table(head, rows)


def threshold_sweep(inputs: DetectorInputs, truth_nlos: np.ndarray, evaluated: np.ndarray,
                    margins_deg: Sequence[float | None], deficits_db: Sequence[float | None]) -> ThresholdSweep:
    """Precision / recall of ``inputs.flags(margin, deficit)`` for every pair of thresholds.

    Parameters
    ----------
    inputs : the decided records' inputs (:func:`detector_inputs`)
    truth_nlos : (n_records,) true NLOS labels (``evaluation.nlos_metrics.truth_labels``)
    evaluated : (n_records,) the records scored (``RecordDecisions.evaluated``)
    margins_deg : top-edge margins, degrees (``perception.margin_deg``; positive flags fewer
        signals; None: no top-edge test, the C/N0 deficit alone)
    deficits_db : C/N0 deficit thresholds, dB (``perception.cn0_deficit_db``; None: geometry only)

    Returns
    -------
    ThresholdSweep
        the scores of ``evaluation.nlos_metrics.nlos_scores`` at every pair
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
        'truly_nlos' (evaluated), 'missed', and the missed split into 'not_decided' (the
        navigator made no decision for the record), 'no_top_edge' (no fresh wall at the
        satellite's azimuth), 'above_top_edge' (a wall, but the satellite is above its top edge
        minus the margin) and 'cn0_not_confirming' (below the edge, C/N0 deficit under the
        threshold)
    """
    ev = np.asarray(evaluated, bool)
    t = np.asarray(truth_nlos, bool) & ev
    missed = t & ~inputs.flags(margin_deg, cn0_deficit_db)
    seen = np.zeros(inputs.n_records, bool)
    seen[inputs.record] = True
    m = missed[inputs.record]
    no_edge = inputs.teb_el_rad <= NO_EDGE_RAD + 1e-12
    below = inputs.below_edge(margin_deg)
    geo_missed = ~below & m
    return {"truly_nlos": int(t.sum()), "missed": int(missed.sum()),
            "not_decided": int(np.sum(missed & ~seen)),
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
    a, b = np.asarray(lidar_nlos, bool), np.asarray(city_nlos, bool)
    ev = np.asarray(evaluated, bool)
    return {"LiDAR top edges (+ C/N0)": nlos_scores(a, truth_nlos, ev),
            "city-model ray casting": nlos_scores(b, truth_nlos, ev),
            "both (AND)": nlos_scores(a & b, truth_nlos, ev),
            "either (OR)": nlos_scores(a | b, truth_nlos, ev)}


def flag_agreement(a: np.ndarray, b: np.ndarray, evaluated: np.ndarray) -> dict[str, float]:
    """How two sets of NLOS flags agree over the evaluated records.

    Returns
    -------
    dict
        'n' (evaluated), 'agree' (records with the same flag), 'share' (agree / n, NaN when
        n = 0), 'only_a', 'only_b' (flagged by one only)
    """
    ev = np.asarray(evaluated, bool)
    x, y = np.asarray(a, bool)[ev], np.asarray(b, bool)[ev]
    n = int(ev.sum())
    agree = int(np.sum(x == y))
    return {"n": n, "agree": agree, "share": agree / n if n else float("nan"),
            "only_a": int(np.sum(x & ~y)), "only_b": int(np.sum(y & ~x))}


__all__ = ["NO_EDGE_RAD", "DetectorInputs", "detector_inputs", "ThresholdSweep", "threshold_sweep",
           "miss_reasons", "combined_scores", "flag_agreement"]
