"""The scenario family's table (issue 17): every family member's run against the bounds that say
the defaults generalise.

The members (``configs/family_*.yaml``) are test cities of other kinds than the built-in canyon:
other latitudes, building heights, street widths, LiDARs and IMUs. None of them is used to tune
or calibrate anything (the calibration scenarios are ``calibration_canyon*.yaml``). This module
reads the run folders ``pgnss run`` wrote (``metrics.json``) and checks, per member:

- ``wls_nc`` <= 0.85 x ``wls`` (2D mean) on the epochs where a correction was applied; beside it
  the two oracles of those epochs (the run's ``nlos_epochs``, evaluation only): the snapshot
  without every truly NLOS signal, and ``wls_nc`` with true excess paths. Where the first is
  not below 0.85 x ``wls``, no exclusion rule can meet the bound there;
- ``fusion_batch`` <= 1.2 m and ``fusion_fixed_lag`` <= 1.4 m (2D mean);
- the graph ahead of the UKF (``fusion_fixed_lag`` zero-delay and ``fusion_batch`` against ``ukf``),
  and, like for like, the graph's offline smoother ahead of the UKF's (``fusion_batch`` against
  ``ukf_smoothed``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputFileError
from ..methods import NLOS_ORACLES

#: the family's bounds (issue 17)
WLS_NC_RATIO_MAX = 0.85
FUSION_BATCH_MAX_M = 1.2
FUSION_FIXED_LAG_MAX_M = 1.4


@dataclass
class FamilyRow:
    """One member's figures (2D means in metres; None where the run has no such method)."""

    name: str
    h_mean_m: dict[str, float | None]
    corrected: dict[str, float | None]  #: 2D mean on the corrected epochs (wls, wls_nc, the oracles)
    n_corrected_epochs: int
    nlos_precision: float | None
    nlos_recall: float | None
    wls_availability: float | None
    checks: dict[str, bool | None] = field(default_factory=dict)

    @property
    def wls_nc_ratio(self) -> float | None:
        return self.corrected_ratio("wls_nc")

    def corrected_ratio(self, name: str) -> float | None:
        """``name`` against ``wls`` on the corrected epochs (None where either is missing)."""
        a, b = self.corrected.get(name), self.corrected.get("wls")
        return None if a is None or not b else a / b


def read_member(run_dir: Path) -> FamilyRow:
    """The figures of one finished run folder.

    Raises
    ------
    InputFileError
        when the folder has no complete ``metrics.json``.
    """
    p = Path(run_dir) / "metrics.json"
    if not p.exists():
        raise InputFileError(p, "no metrics.json: the run did not finish")
    m = json.loads(p.read_text())
    if not m.get("complete", False):
        raise InputFileError(p, "the run is marked incomplete")
    meth = m.get("methods", {})

    def h(name: str) -> float | None:
        v = meth.get(name, {}).get("h_mean_m")
        return None if v is None else float(v)

    names = ("wls", "wls_nc", "fgo_batch", "fgo_fixed_lag", "fusion_batch", "fusion_fixed_lag",
             "fusion_fixed_lag_filter", "ukf", "ukf_smoothed")
    ne = m.get("nlos_epochs", {}) or {}
    corrected = {k: (None if k not in ne or ne[k]["h_mean_m"] is None else float(ne[k]["h_mean_m"]))
                 for k in ("wls", "wls_nc") + NLOS_ORACLES}
    nl = m.get("nlos") or {}
    row = FamilyRow(str(m.get("dataset") or Path(run_dir).name), {k: h(k) for k in names}, corrected,
                    int(ne.get("wls", {}).get("n_epochs", 0)),
                    nl.get("precision"), nl.get("recall"), meth.get("wls", {}).get("availability"))
    row.checks = check(row)
    return row


def check(row: FamilyRow) -> dict[str, bool | None]:
    """The bounds of the module docstring (None: a figure is missing)."""
    r, hm = row.wls_nc_ratio, row.h_mean_m

    def le(a, b):
        return None if a is None or b is None else a <= b

    return {"wls_nc <= 0.85 wls (corrected epochs)": le(r, WLS_NC_RATIO_MAX),
            "fusion_batch <= 1.2 m": le(hm.get("fusion_batch"), FUSION_BATCH_MAX_M),
            "fusion_fixed_lag <= 1.4 m": le(hm.get("fusion_fixed_lag"), FUSION_FIXED_LAG_MAX_M),
            "fusion_batch < ukf": le(hm.get("fusion_batch"), hm.get("ukf")),
            "fusion_fixed_lag (zero delay) < ukf": le(hm.get("fusion_fixed_lag_filter"), hm.get("ukf")),
            # like for like: offline smoother against offline smoother
            "fusion_batch < ukf_smoothed": le(hm.get("fusion_batch"), hm.get("ukf_smoothed"))}


def family_table(rows: list[FamilyRow]) -> str:
    """Markdown: one row per member with its figures, then which bounds each member misses."""

    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)

    lines = ["| member | wls (avail.) | wls_nc / wls, corrected epochs | oracles / wls: exclusion, true excess | "
             "NLOS P / R | fgo_batch | fgo_fixed_lag | fusion_batch | fusion_fixed_lag (zero-delay) | ukf (smoothed) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        hm = r.h_mean_m
        lines.append(
            f"| {r.name} | {f(hm['wls'])} ({f(r.wls_availability and 100 * r.wls_availability, '{:.0f}')} %) | "
            f"{f(r.corrected['wls_nc'])} / {f(r.corrected['wls'])} = {f(r.wls_nc_ratio)} ({r.n_corrected_epochs}) | "
            f"{f(r.corrected_ratio(NLOS_ORACLES[0]))}, {f(r.corrected_ratio(NLOS_ORACLES[1]))} | "
            f"{f(r.nlos_precision)} / {f(r.nlos_recall)} | {f(hm['fgo_batch'])} | {f(hm['fgo_fixed_lag'])} | "
            f"{f(hm['fusion_batch'])} | {f(hm['fusion_fixed_lag'])} ({f(hm['fusion_fixed_lag_filter'])}) | "
            f"{f(hm['ukf'])} ({f(hm['ukf_smoothed'])}) |")
    lines += ["", "| member | " + " | ".join(rows[0].checks) + " |", "|---|" + "---|" * len(rows[0].checks)]
    for r in rows:
        lines.append(f"| {r.name} | " + " | ".join({True: "met", False: "**missed**", None: "-"}[v]
                                                  for v in r.checks.values()) + " |")
    return "\n".join(lines)
