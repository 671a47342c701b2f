"""The run report (Markdown): comparison table, runtimes, figures, completeness."""

from __future__ import annotations

from pathlib import Path

from .metrics import ErrorStats

# Wen et al. Table I columns (mean, std, availability) plus RMS, 95th percentile and maximum.
_TABLE = (("h_mean_m", "mean (m)"), ("h_std_m", "std (m)"), ("availability", "availability"),
          ("h_rms_m", "RMS (m)"), ("h_p95_m", "95th (m)"), ("h_max_m", "max (m)"))


def _fmt(key: str, v) -> str:
    if v is None:
        return "-"
    if key == "availability":
        return f"{100 * v:.1f} %"
    return f"{v:.2f}"


def write_report(path: str | Path, dataset: str, metrics: dict, stats: dict[str, ErrorStats],
                 plots: list[Path], truth_label: str) -> Path:
    lines = [f"# pgnss_graph run: {dataset}", ""]
    if not metrics.get("complete", True):
        lines += ["> **INCOMPLETE RUN**: some methods failed; their rows are missing.", ""]
        for name, why in metrics.get("errors", {}).items():
            lines.append(f"> - `{name}`: {why}")
        lines.append("")
    methods = metrics["methods"]
    if stats:
        lines += [f"Horizontal errors against {truth_label} (ENU at the true position).", "",
                  "| method | " + " | ".join(c for _, c in _TABLE) + " | vertical RMS (m) | epochs |",
                  "|---|" + "---|" * (len(_TABLE) + 2)]
        for name, m in methods.items():
            if name not in stats:
                continue
            row = [_fmt(k, m.get(k)) for k, _ in _TABLE]
            lines.append(f"| {name} | " + " | ".join(row) + f" | {_fmt('v', m.get('v_rms_m'))} | "
                         f"{m.get('n_epochs', '-')} |")
    else:
        lines += ["No ground truth for this dataset: only availability is reported.", "",
                  "| method | availability | epochs |", "|---|---|---|"]
        for name, m in methods.items():
            lines.append(f"| {name} | {_fmt('availability', m.get('availability'))} | {m.get('n_epochs')} |")
    nl = metrics.get("nlos")
    if nl:
        lines += ["", "## Perceived-environment NLOS", ""]
        if nl.get("precision") is not None:
            lines.append(f"NLOS classification against the simulator's labels: precision "
                         f"{nl['precision']:.3f}, recall {nl['recall']:.3f} ({nl['n_flagged']} flagged, "
                         f"{nl['n_true']} truly NLOS of {nl['n_evaluated']} signals).")
        lines.append(f"{nl['n_corrected']} measurements corrected, {nl['n_excluded']} excluded; "
                     f"{nl['frames_used']} LiDAR frames at {1e3 * nl['seconds_per_frame']:.0f} ms each "
                     "(one frame per GNSS epoch).")
        t2 = metrics.get("nlos_epochs")
        if t2:
            lines += ["", "Only epochs where a correction was applied (Wen et al. Table II):", "",
                      "| method | mean (m) | std (m) | RMS (m) | availability | epochs |", "|---|---|---|---|---|---|"]
            for name, m in t2.items():
                lines.append(f"| {name} | {_fmt('m', m['h_mean_m'])} | {_fmt('m', m['h_std_m'])} | "
                             f"{_fmt('m', m['h_rms_m'])} | {_fmt('availability', m['availability'])} | "
                             f"{m['n_epochs']} |")
    lines += ["", "## Runtime", "", "| method | total (s) | per-epoch latency p95 (ms) |", "|---|---|---|"]
    for name, m in methods.items():
        lat = m.get("epoch_latency_p95_ms")
        lines.append(f"| {name} | {m['runtime_s']:.3f} | {'-' if lat is None else f'{lat:.2f}'} |")
    if plots:
        lines += ["", "## Figures", ""]
        for p in plots:
            lines.append(f"![{p.stem}](plots/{p.name})")
    lines += ["", "Files: `metrics.json`, `config.yaml` (resolved), `trajectories/<method>.csv|.tum`.",
              f"pgnss_graph {metrics.get('pgnss_graph', '')}", ""]
    Path(path).write_text("\n".join(lines))
    return Path(path)
