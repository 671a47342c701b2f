"""Plain-text and Markdown tables of error statistics (no terminal library needed)."""

from __future__ import annotations

import math

from .metrics import ErrorStats

_COLUMNS = (("h_mean_m", "H mean"), ("h_std_m", "H std"), ("h_rms_m", "H RMS"), ("h_p50_m", "H p50"),
            ("h_p95_m", "H p95"), ("h_max_m", "H max"), ("v_mean_m", "V mean"), ("v_rms_m", "V RMS"),
            ("v_p95_m", "V p95"), ("v_max_m", "V max"))


def _fmt(v: float) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"


def stats_rows(stats: dict[str, ErrorStats]) -> tuple[list[str], list[list[str]]]:
    header = ["method"] + [c[1] for c in _COLUMNS] + ["avail %", "epochs"]
    rows = []
    for name, s in stats.items():
        d = s.as_dict()
        rows.append([name] + [_fmt(d[k]) for k, _ in _COLUMNS]
                    + [f"{100 * s.availability:.1f}", str(s.n_epochs)])
    return header, rows


def stats_table(stats: dict[str, ErrorStats]) -> str:
    """Aligned text table; errors in metres (H horizontal, V vertical)."""
    header, rows = stats_rows(stats)
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(len(header))]
    lines = ["  ".join(h.rjust(w) if i else h.ljust(w) for i, (h, w) in enumerate(zip(header, widths)))]
    for r in rows:
        lines.append("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))))
    return "\n".join(lines) + "\n(errors in metres: H horizontal, V vertical)"


def stats_markdown(stats: dict[str, ErrorStats]) -> str:
    header, rows = stats_rows(stats)
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)
