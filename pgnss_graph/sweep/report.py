"""The sweep's summary: ``summary.json`` (the statistics), ``summary.md`` and ``means.png``."""

from __future__ import annotations

import math
from pathlib import Path

from ..evaluation.sweep_stats import COMMON, METRICS, POOLED
from ..io.solution_files import atomic_write, write_json
from .spec import SweepSpec


def _f(v, nd: int = 2) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def _ci(d: dict, nd: int = 2, scale: float = 1.0) -> str:
    if d["n"] == 0:
        return "–"
    m = d["mean"] * scale
    if not math.isfinite(d["lo"]):
        return f"{m:.{nd}f}"
    return f"{m:.{nd}f} ± {(d['hi'] - d['lo']) * scale / 2:.{nd}f}"


def summary_markdown(spec: SweepSpec, summary: dict, table: list[dict], failed: dict[str, str]) -> str:
    """The report: means with intervals per (scenario, variant), the paired comparisons, failures."""
    pct = round(100 * summary["level"])
    n_ok = len({(r["scenario"], r["variant"], r["seed"], r["method"]) for r in table if r["status"] == "ok"})
    lines = [f"# Sweep {spec.name}", "",
             f"{n_ok} finished cells; methods {', '.join(m.value for m in spec.methods)}; "
             f"seeds {spec.seeds if spec.seeds else 'of the scenario files'}. "
             f"Means across seeds with {pct} % Student-t intervals (± half-width); errors are 2D "
             "(horizontal), in metres; availability in %.", ""]
    by_group: dict[tuple[str, str], list[dict]] = {}
    for e in summary["means"]:
        by_group.setdefault((e["scenario"], e["variant"]), []).append(e)
    for (sc, var), es in by_group.items():
        lines += [f"## {sc} [{var}]", ""]
        if sc == POOLED:
            lines += ["Every (scenario, seed) data set one sample (`pool_scenarios`): 'seeds' counts the "
                      "data sets, and a pair is the same city's two figures.", ""]
        lines += ["| trajectory | seeds | mean error (m) | median (m) | p95 (m) | availability (%) |",
                  "|---|---:|---:|---:|---:|---:|"]
        for e in sorted(es, key=lambda e: e["trajectory"]):
            lines.append(f"| {e['trajectory']} | {e['n_seeds']} | {_ci(e['h_mean_m'])} | "
                         f"{_f(e['h_mean_m'].get('median'))} | {_ci(e['h_p95_m'])} | "
                         f"{_ci(e['availability'], 1, 100.0)} |")
        lines.append("")
        lines += _pairs_table([p for p in summary["pairs"] if (p["scenario"], p["variant"]) == (sc, var)])
    across = [p for p in summary["pairs"] if (p["scenario"], p["variant"]) not in by_group]
    if across:
        lines += ["## Across variants", ""]
        for sc in sorted({p["scenario"] for p in across}):
            lines += [f"{sc}:", ""] + _pairs_table([p for p in across if p["scenario"] == sc])
    missing = [f"{a} − {b}" for a, b in spec.pairings
               if not any((p["a"], p["b"]) == (a, b) for p in summary["pairs"])]
    if missing:
        lines += [f"Pairings without both trajectories in any finished cell: {', '.join(missing)}.", ""]
    if failed:
        lines += ["## Failed cells", "", "They are run again when the sweep is rerun into this folder.", ""]
        lines += [f"- {k}: {v}" for k, v in failed.items()] + [""]
    lines += ["![means](means.png)", ""]
    return "\n".join(lines)


def _pairs_table(pairs: list[dict]) -> list[str]:
    if not pairs:
        return []
    lines = ["Paired per seed (a − b; a negative error difference: a better; "
             f"{COMMON}: each side's mean error on the epochs both have a solution for):", "",
             "| a − b | metric | seeds | mean difference | a wins | Wilcoxon p | note |",
             "|---|---|---:|---:|---:|---:|---|"]
    for p in pairs:
        for m in [*METRICS, COMMON]:
            if m not in p:
                continue
            c = p[m]
            scale = 100.0 if m == "availability" else 1.0
            lines.append(f"| {p['a']} − {p['b']} | {m} | {c['n']} | {_ci(c['diff'], 2, scale)} | "
                         f"{c['won']}/{c['n']} | {_f(c['p_value'], 3)} | {c['note']} |")
    return lines + [""]


def write_summary(out: Path, spec: SweepSpec, summary: dict, table: list[dict], failed: dict[str, str]) -> None:
    from ..evaluation.plots import sweep_means

    write_json(out / "summary.json", summary)
    if summary["means"]:
        sweep_means(summary["means"], out / "means.png", title=f"sweep {spec.name}")
    with atomic_write(out / "summary.md") as f:
        f.write(summary_markdown(spec, summary, table, failed))


__all__ = ["summary_markdown", "write_summary"]
