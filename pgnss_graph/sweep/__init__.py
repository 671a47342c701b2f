"""Seed sweeps on Dask distributed (``pgnss sweep``): scenarios x seeds x overrides x methods,
resumable, with confidence intervals and paired comparisons (``evaluation.sweep_stats``)."""

from __future__ import annotations

from .runner import SweepResult, read_table, run_sweep
from .spec import Cell, SweepSpec, expand_cells, load_sweep

__all__ = ["SweepSpec", "Cell", "SweepResult", "load_sweep", "expand_cells", "run_sweep", "read_table"]
