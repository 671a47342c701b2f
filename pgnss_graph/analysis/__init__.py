"""Research helpers for the notebooks (``notebooks/``), on the public API.

The notebooks stay thin: they load a data set and run navigators through ``import pgnss_graph
as pg`` (or ``pg.run`` for a whole run folder) and call these functions. The maths takes arrays,
trajectories or a navigator's ``records`` and returns arrays, dataclasses or markdown (no I/O
except reading the simulator's ``satellites.csv`` and writing skyplot PNGs); figures are
``matplotlib.figure.Figure`` objects built without pyplot.

Modules (one concept each):

- :mod:`.tables` — markdown tables of a run's ``metrics.json``, ``METHOD_NOTES``, ``notebook_run_dir``
- :mod:`.signal_truth` — the simulator's per-signal truth matched to the code-observable records
- :mod:`.corrections` — mirror-image corrections against the true excess paths
- :mod:`.detector` — the LiDAR NLOS detector recomputed from the recorded per-epoch inputs:
  threshold sweep, miss reasons, combined scores, agreement of two sets of flags
- :mod:`.skyplots` — the busiest epochs and their skyplots
- :mod:`.comparison` — errors, latency, paired errors on common epochs, city-model match counts
- :mod:`.variants` — navigator re-runs with other settings (lag sweep, kernels online) and
  offline batch re-solves of a navigator's records with other kernels
- :mod:`.figures` — the figures of all of the above

Also re-exported, so that a notebook needs nothing but ``pgnss_graph`` and this package:
``decisions_per_record`` / ``RecordDecisions`` (a navigator's decisions per record),
``nlos_scores`` / ``truth_labels`` (precision and recall against the simulator's labels) and
``observability`` (the Lie-derivative rank test of the UKF's model, loaded on first use).

What the redesign around the causal navigator removed from the old ``analysis.py``, and why:

- ``rover_observables``: ``ds.gnss().rover`` is the code observables the decisions index.
- ``cn0_envelope`` (a whole-drive envelope fitted from first-pass ``fgo_batch_raw`` positions):
  the navigator learns its envelope online and records each signal's deficit at decision time
  (``EpochDecisions.cn0_deficit_db``), which the detector inputs use as they are.
- ``view_records`` (``perception.run.EpochView`` rows): decisions carry their record indices
  (``EpochDecisions.rec_index``).
- ``graph_inputs`` / ``solve_graph`` / ``GraphInputs`` (GNSS epochs rebuilt from a run, solved by
  ``estimators.batch`` / ``run_fixed_lag`` directly) and ``fusion_inputs`` / ``solve_fusion`` /
  ``FusionInputs`` / ``_estimate_from_result`` (the fusion batch with a rebuilt NLOS gate): the
  navigator's decisions depend on its own predictions, so a lag or an online kernel is a re-run
  of the navigator on the same events (:func:`navigator_variant`), and a batch with another
  kernel is ``OfflineBatch`` on the navigator's records (:func:`batch_variant`).
- ``MethodResult``-based helpers now take ``Trajectory`` objects (the one trajectory type).
"""

from __future__ import annotations

import importlib

from ..evaluation.nlos_metrics import nlos_scores, truth_labels
from ..navigation.nlos import RecordDecisions, decisions_per_record
from .comparison import (kind_of, latency_summary, latency_table, match_counts, method_errors, method_metrics,
                         paired_comparison, paired_table, rejection_reasons)
from .corrections import CorrectionErrors, correction_errors, correction_errors_from_truth
from .detector import (NO_EDGE_RAD, DetectorInputs, ThresholdSweep, combined_scores, detector_inputs,
                       flag_agreement, miss_reasons, threshold_sweep)
from .figures import (plot_correction_errors, plot_error_cdf, plot_error_over_time, plot_kernel_ablation,
                      plot_lag_sweep, plot_latency, plot_threshold_sweep)
from .signal_truth import SignalTruth, match_signal_truth, read_signal_truth, signal_truth
from .skyplots import busiest_epochs, skyplots
from .tables import (METHOD_NOTES, NLOS_EPOCH_COLUMNS, TABLE_COLUMNS, comparison_table, format_value, fusion_table,
                     markdown_table, nlos_scores_table, notebook_run_dir)
from .variants import (ABLATION_KERNELS, KERNEL_FACTORS, LagSweep, Variant, batch_variant, evaluated_variant,
                       kernel_ablation, kernel_label, lag_sweep, max_difference_m, navigator_factory,
                       navigator_variant, online_kernel_ablation, variants_table, with_kernel, with_lag)

#: loaded on first use (they import GTSAM)
_LAZY = {"observability": "..estimators.observability", "OBSERVABILITY_MEASUREMENTS": "..estimators.observability"}


def __getattr__(name: str):
    if name in _LAZY:
        mod = importlib.import_module(_LAZY[name], __name__)
        return getattr(mod, "MEASUREMENTS" if name == "OBSERVABILITY_MEASUREMENTS" else name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    # tables
    "TABLE_COLUMNS", "NLOS_EPOCH_COLUMNS", "METHOD_NOTES", "notebook_run_dir", "format_value", "markdown_table",
    "comparison_table", "fusion_table", "nlos_scores_table",
    # truth, corrections, the detector, skyplots
    "SignalTruth", "read_signal_truth", "match_signal_truth", "signal_truth", "CorrectionErrors",
    "correction_errors_from_truth", "correction_errors", "NO_EDGE_RAD", "DetectorInputs", "detector_inputs",
    "ThresholdSweep", "threshold_sweep", "miss_reasons", "combined_scores", "flag_agreement", "busiest_epochs",
    "skyplots",
    # estimator comparisons and variants
    "method_errors", "latency_summary", "kind_of", "latency_table", "method_metrics", "paired_comparison",
    "paired_table", "rejection_reasons", "match_counts", "ABLATION_KERNELS", "KERNEL_FACTORS", "kernel_label",
    "with_kernel", "with_lag", "navigator_factory", "Variant", "evaluated_variant", "navigator_variant",
    "batch_variant", "LagSweep", "lag_sweep", "kernel_ablation", "online_kernel_ablation", "max_difference_m",
    "variants_table",
    # figures
    "plot_correction_errors", "plot_threshold_sweep", "plot_error_over_time", "plot_error_cdf", "plot_latency",
    "plot_lag_sweep", "plot_kernel_ablation",
    # re-exported library names
    "decisions_per_record", "RecordDecisions", "nlos_scores", "truth_labels", "observability",
    "OBSERVABILITY_MEASUREMENTS",
]
