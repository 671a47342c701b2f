"""Mirror-image NLOS corrections against the simulator's true excess paths.

A navigator corrects a signal it decided NLOS by the excess path of a reflecting wall (LiDAR,
or the city model's shortest free reflection): ``EpochDecisions.action == 'corrected'`` with
the correction in ``excess_m``. Spread over the records of the code observables
(``navigation.nlos.decisions_per_record``) they are compared here with the simulator's
per-signal truth (:mod:`.signal_truth`). Maths only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..gnss.observables import CodeObservables
from .signal_truth import SignalTruth, signal_truth
from .tables import markdown_table


@dataclass
class CorrectionErrors:
    """The corrections against the true excess path, one entry per corrected record.

    Attributes
    ----------
    record : (m,) record indices into the code observables
    epoch, sat : (m,) epoch index (of the code observables) and satellite id
    state : (m,) the simulator's true state of the signal ('' where it has no row)
    true_excess_m : (m,) true excess path, metres (0 for LOS; NaN where the simulator has no row)
    est_excess_m : (m,) the correction subtracted from the pseudorange, metres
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
        """Per true state ('all', 'nlos_reflected', 'nlos_diffuse', 'los'): count 'n', 'mean_m',
        'median_m', 'rms_m' of the error, 'median_abs_m', and the share of corrections within 1 m
        and 5 m of the truth ('within_1m', 'within_5m'); NaN where a state has no corrections;
        corrections without a truth row are not counted."""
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
        """:meth:`summary` as markdown (states without corrections left out)."""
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
    action, excess_m : (n,) per-record decision and correction, metres (``RecordDecisions``)
    co : the code observables the records belong to (n records)
    truth : per-record simulator truth (:func:`~.signal_truth.match_signal_truth`)
    only : (n,) optional mask of the records to consider
    """
    sel = np.asarray(action) == "corrected"
    if only is not None:
        sel &= np.asarray(only, bool)
    idx = np.nonzero(sel)[0]
    return CorrectionErrors(idx, co.epoch[idx], np.asarray(co.sat)[idx], truth.state[idx],
                            truth.excess_m[idx], np.asarray(excess_m, float)[idx])


def correction_errors(decisions, satellites_csv: str | Path, co: CodeObservables,
                      evaluated_only: bool = True) -> CorrectionErrors:
    """A navigator's mirror-image corrections against the simulator's true excess paths.

    Parameters
    ----------
    decisions : ``navigation.nlos.RecordDecisions`` (``decisions_per_record(nav.records,
        co.pr_m.size)``): per-record ``action``, ``excess_m``, ``evaluated``
    satellites_csv : the simulator's per-signal truth (``ds.data.satellites_csv``)
    co : the rover code observables the decisions index (``ds.gnss().rover``)
    evaluated_only : only the records the navigator decided (above the elevation mask, in an
        epoch it processed: the ones the estimators use); False: every corrected record
    """
    return correction_errors_from_truth(decisions.action, decisions.excess_m, co,
                                        signal_truth(satellites_csv, co),
                                        decisions.evaluated if evaluated_only else None)


__all__ = ["CorrectionErrors", "correction_errors_from_truth", "correction_errors"]
