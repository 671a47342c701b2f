"""NLOS classification scores against per-signal truth labels (the simulator's satellites.csv)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..gnss.observables import CodeObservables


def truth_labels(satellites_csv: str | Path, co: CodeObservables) -> np.ndarray:
    """(n_records,) True where the signal is NLOS (reflected or diffuse), False LOS, and
    ``None``-free: records missing from the file count as LOS-unknown -> False with a mask."""
    lab: dict[tuple[float, str], bool] = {}
    with open(satellites_csv) as f:
        for r in csv.DictReader(f):
            lab[(round(float(r["tow_s"]), 3), r["sat"])] = r["state"] != "los"
    tow = np.round(co.epoch_tow_s[co.epoch], 3)
    return np.array([lab.get((float(t), str(s)), False) for t, s in zip(tow, co.sat)])


def nlos_scores(flagged: np.ndarray, truth_nlos: np.ndarray, evaluated: np.ndarray) -> dict:
    """Precision, recall and counts over the evaluated records (NLOS = positive class)."""
    f = np.asarray(flagged, bool)[evaluated]
    t = np.asarray(truth_nlos, bool)[evaluated]
    tp = int(np.sum(f & t))
    n_flag, n_true = int(f.sum()), int(t.sum())
    return {"precision": round(tp / n_flag, 4) if n_flag else None,
            "recall": round(tp / n_true, 4) if n_true else None,
            "n_flagged": n_flag, "n_true": n_true, "n_evaluated": int(evaluated.sum()),
            "true_positives": tp}
