"""The simulator's per-signal truth (``satellites.csv``) matched to the records of the code
observables (``LoadedDataset.gnss().rover``: one record per epoch and satellite, the records
``EpochDecisions.rec_index`` indexes).

``read_signal_truth`` is the only I/O; matching takes arrays and returns arrays.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..gnss.observables import CodeObservables


@dataclass
class SignalTruth:
    """Per record of the code observables.

    Attributes
    ----------
    state : (n,) the simulator's state: 'los', 'nlos_reflected' (arrives only by a reflection),
        'nlos_diffuse' (blocked, delayed by no wall model); '' where the file has no row
    excess_m : (n,) true excess path, metres (0 for LOS, NaN where missing)
    cn0_dbhz : (n,) simulated C/N0, dB-Hz (NaN where missing)
    """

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
    """Per-record truth from a :func:`read_signal_truth` table (records keyed by their epoch's
    time of week, to the millisecond, and satellite)."""
    tow = np.round(co.epoch_tow_s[co.epoch], 3)
    rows = [table.get((float(t), str(s)), ("", np.nan, np.nan)) for t, s in zip(tow, co.sat)]
    state = np.array([r[0] for r in rows], dtype="<U16")
    return SignalTruth(state, np.array([r[1] for r in rows], float), np.array([r[2] for r in rows], float))


def signal_truth(satellites_csv: str | Path, co: CodeObservables) -> SignalTruth:
    """``match_signal_truth(read_signal_truth(satellites_csv), co)``."""
    return match_signal_truth(read_signal_truth(satellites_csv), co)


__all__ = ["SignalTruth", "read_signal_truth", "match_signal_truth", "signal_truth"]
