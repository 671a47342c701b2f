"""Skyplots of a navigator's NLOS decisions: which epochs to show, and the figures.

Each ``EpochRecord.decisions`` (``navigation.nlos.EpochDecisions``) holds what a skyplot needs:
the LiDAR top edges seen from the *predicted* antenna, and each satellite's azimuth, elevation
and action (``evaluation.plots.skyplot`` takes it as it is). The run report picks its skyplots
the same way as :func:`busiest_epochs`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np


def _with_edges(records) -> dict[int, object]:
    return {int(r.k): r for r in records if r.decisions is not None and r.decisions.edges is not None}


def busiest_epochs(records, n: int = 3) -> list[int]:
    """The epoch numbers ``k`` of the ``n`` records with the most non-LOS decisions (ties: the
    earliest), in time order; only records whose decisions have top edges (a LiDAR) count."""
    recs = _with_edges(records)
    order = sorted(recs, key=lambda k: (-int(np.sum(recs[k].decisions.action != "los")), k))
    return sorted(order[:n])


def skyplots(records, truth_nlos: np.ndarray | None, out_dir: str | Path, epochs: Sequence[int],
             name: str = "") -> list[Path]:
    """``evaluation.plots.skyplot`` of the given epochs' decisions, the truly NLOS signals
    ringed; PNG files ``skyplot_epoch<k>.png`` in ``out_dir`` (created).

    Parameters
    ----------
    records : a navigator's ``records``
    truth_nlos : (n_records,) true NLOS labels of the code observables the decisions index, or None
    out_dir : folder for the PNG files
    epochs : epoch numbers ``k`` (e.g. :func:`busiest_epochs`)
    name : data set name for the titles

    Returns
    -------
    list[Path]
        the PNG files, in the order of ``epochs``
    """
    from ..evaluation.plots import skyplot

    recs = _with_edges(records)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in epochs:
        if k not in recs:
            raise ValueError(f"epoch {k} has no decisions with top edges")
        d = recs[k].decisions
        tn = None if truth_nlos is None else np.asarray(truth_nlos, bool)[np.asarray(d.rec_index, int)]
        n_nlos = int(np.sum(d.action != "los"))
        title = f"{name + ': ' if name else ''}epoch {k}, {n_nlos} NLOS decisions (at the prediction)"
        paths.append(skyplot(d, out / f"skyplot_epoch{k:04d}.png", title, tn))
    return paths


__all__ = ["busiest_epochs", "skyplots"]
