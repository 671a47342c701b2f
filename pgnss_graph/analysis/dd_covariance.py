"""Which pseudorange variance model fits a data set's double differences? (``pgnss dd-consistency``)

Loads a data set with a base station once per model (``graph.pseudorange_variance``), takes the
single differences its GNSS events carry (with the variances the graph would use, rover and
base of the same model) and scores each model with ``evaluation.dd_consistency``: the scale is
fitted on the first ``calibration_share`` of the epochs (by time), the model judged on the rest.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import RunConfig, load_run_config
from ..errors import ConfigError, PgnssError
from ..evaluation.dd_consistency import ConsistencySummary, SdEpoch, fit_epoch, summarise
from ..gnss.weighting import VARIANCE_MODELS


def sd_epochs(config: RunConfig) -> list[SdEpoch]:
    """The single-difference epochs of a run configuration's data set (its variance model)."""
    from ..api import load_dataset

    ds = load_dataset(config)
    out = []
    for ev in ds.gnss().events:
        e = ev.epoch
        if e.sd_m is None:
            raise ConfigError(f"{ds.name}: the data set has no base station; double differences need one "
                              "(dataset.base_obs for RINEX)")
        out.append(SdEpoch(e.t_s, e.sd_m, e.sd_sigma_m**2, e.sat_pos_ecef_m, e.sat_clk_s, e.system, e.el_rad,
                           e.cn0_dbhz, e.spp_ecef_m))
    return out


#: how the epochs are split into calibration (the scale) and held-out (the judgement) ones
SPLITS = ("first", "last", "alternate")


def calibration_mask(t_s: np.ndarray, split: str, share: float = 0.5) -> np.ndarray:
    """(n,) True for the calibration epochs: the ``first`` or ``last`` ``share`` of the drive's
    time span, or every other epoch (``alternate``; the halves then see the same streets)."""
    t = np.asarray(t_s, float)
    if split == "first":
        return t <= t.min() + share * (t.max() - t.min())
    if split == "last":
        return t >= t.max() - share * (t.max() - t.min())
    if split == "alternate":
        return np.arange(t.size) % 2 == 0
    raise ConfigError(f"unknown split {split!r} (one of {', '.join(SPLITS)})")


def dd_consistency(config: str | Path | RunConfig, models: tuple[str, ...] = VARIANCE_MODELS,
                   splits: tuple[str, ...] = ("first",), calibration_share: float = 0.5
                   ) -> dict[str, list[ConsistencySummary]]:
    """Per split (see :func:`calibration_mask`), one :class:`ConsistencySummary` per variance
    model on the data set of ``config``. The data set is loaded once per model."""
    if not 0.0 < calibration_share < 1.0:
        raise ConfigError(f"calibration share must be in (0, 1), got {calibration_share}")
    for sp in splits:
        if sp not in SPLITS:
            raise ConfigError(f"unknown split {sp!r} (one of {', '.join(SPLITS)})")
    for m in models:
        if m not in VARIANCE_MODELS:
            raise ConfigError(f"unknown pseudorange variance model {m!r} (one of {', '.join(VARIANCE_MODELS)})")
    base = config if isinstance(config, RunConfig) else load_run_config(config)
    out: dict[str, list[ConsistencySummary]] = {sp: [] for sp in splits}
    for m in models:
        cfg = base.model_copy(update={"graph": base.graph.model_copy(update={"pseudorange_variance": m})})
        eps = sd_epochs(cfg)
        t = np.array([e.t_s for e in eps])
        fits = [fit_epoch(e) for e in eps]
        for sp in splits:
            try:
                out[sp].append(summarise(m, fits, calibration_mask(t, sp, calibration_share)))
            except ValueError as exc:  # too few epochs with a redundant double-difference set
                raise PgnssError(f"{base.name or 'data set'}: {m} model, {sp} split: {exc} "
                                 f"({sum(f.ok for f in fits)} of {len(fits)} epochs have more single "
                                 "differences than unknowns)") from None
    return out


def consistency_table(summaries: list[ConsistencySummary]) -> str:
    """Markdown: one row per model (held-out epochs), then the binned standardised residuals."""
    lines = ["| model | scale s | held-out epochs | mean T/dof | median T/dof | > chi2 95 % | KS | "
             "REML / dof | spread C/N0 bins | spread elevation bins |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        lines.append(f"| {s.model} | {s.scale:.3f} | {s.n_heldout} | {s.mean_t_dof:.2f} | {s.median_t_dof:.2f} | "
                     f"{100 * s.exceed_95:.1f} % | {s.ks:.3f} | {s.reml_per_dof:.3f} | {s.bin_spread_cn0:.2f} | "
                     f"{s.bin_spread_el:.2f} |")
    lines += ["", "Mean squared standardised residual per bin (1 = consistent; count in brackets):", "",
              "| bin | " + " | ".join(s.model for s in summaries) + " |",
              "|---|" + "---|" * len(summaries)]
    for k in range(len(summaries[0].w2_by_cn0)):
        label = summaries[0].w2_by_cn0[k][0]
        lines.append(f"| {label} | " + " | ".join(f"{s.w2_by_cn0[k][2]:.2f} ({s.w2_by_cn0[k][1]})"
                                                 for s in summaries) + " |")
    for k in range(len(summaries[0].w2_by_el)):
        label = summaries[0].w2_by_el[k][0]
        lines.append(f"| {label} | " + " | ".join(f"{s.w2_by_el[k][2]:.2f} ({s.w2_by_el[k][1]})"
                                                 for s in summaries) + " |")
    return "\n".join(lines)
