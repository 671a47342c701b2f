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


def _f3(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def _fusion_section(fu: dict) -> list[str]:
    """LiDAR odometry, city-model matches (errors, NEES band) and ray-cast NLOS."""
    lines = ["", "## LiDAR odometry and city model", ""]
    od = fu.get("odometry", {})
    txt = (f"KISS-ICP registered {od.get('frames_registered')} frames ({od.get('frames_skipped')} skipped) at "
           f"{1e3 * (od.get('seconds_per_frame') or 0):.0f} ms per frame; {od.get('relative_poses')} relative "
           f"poses between {od.get('epochs')} GNSS epochs.")
    if od.get("drift_pct_of_distance") is not None:
        txt += (f" Against the truth: drift {od['drift_pct_of_distance']:.2f} % of the "
                f"{od['distance_m']:.0f} m travelled ({od['drift_h_pct_of_distance']:.2f} % horizontal, "
                f"{od['n_chains']} chain(s)), relative translation error median "
                f"{100 * od['rel_trans_err_median_m']:.1f} cm, 95th {100 * od['rel_trans_err_p95_m']:.1f} cm.")
    lines.append(txt)
    gate = od.get("gate") or {}
    if gate:
        dg = od.get("degeneracy") or {}
        lines += ["", "Odometry gate (each interval tested against the epoch's GNSS fix and the motion model, "
                  "chi-square "
                  f"bound {next(iter(gate.values()))['threshold_nis']:.1f}; see `plots/odometry_gate.png`); "
                  f"registration eigenvalue ratio median {dg.get('median')}, minimum {dg.get('min')}, "
                  f"{dg.get('degenerate_intervals', 0)} degenerate interval(s):", "",
                  "| navigator | intervals | used | rejected | untested | degenerate |", "|---|---|---|---|---|---|"]
        for name, g in gate.items():
            lines.append(f"| {name} | {g['intervals']} | {g['used']} | {g['rejected']} | {g['untested']} | "
                         f"{g['degenerate']} |")
        rej = next(iter(gate.values())).get("rejections") or []
        for r in rej[:5]:
            lines.append(f"- epoch {r['k']}: {r['reason']}")
    ma = {k: v for k, v in fu.get("matching", {}).items() if isinstance(v, dict)}
    if ma:
        lines += ["", "Scan-to-model matches (the imperfect map), errors of the accepted priors against the "
                  "truth, and their NEES (3 dof; consistent when the time-average lies in its 95 % band):", "",
                  "| method | attempted | accepted | h error mean (m) | h error 95th (m) | median sigma_h (m) | "
                  "NEES mean | 95 % band | inside 95 % ellipsoid |", "|---|---|---|---|---|---|---|---|---|"]
        for name, m in ma.items():
            band = m.get("nees_band_95")
            lines.append(
                f"| {name} | {m['n_attempted']} | {m['n_accepted']} | {_fmt('m', m.get('h_err_mean_m'))} | "
                f"{_fmt('m', m.get('h_err_p95_m'))} | {_fmt('m', m.get('sigma_h_median_m'))} | "
                f"{_fmt('m', m.get('nees_mean'))} | {'-' if not band else f'{band[0]:.2f}-{band[1]:.2f}'} | "
                f"{_pct(m.get('inside_95_ellipsoid'))} |")
        rej = next((m.get("rejected") for m in ma.values() if m.get("rejected")), None)
        if rej:
            lines += ["", "Rejected matches by reason: " + ", ".join(f"{k} {v}" for k, v in rej.items()) + "."]
        sec = fu.get("matching", {}).get("seconds_per_match")
        if sec is not None:
            lines.append(f"One match takes {1e3 * sec:.0f} ms.")
    nl = fu.get("nlos_by_ray_casting")
    if nl:
        lines += ["", f"NLOS by ray casting against the city model (mode `{fu.get('city_model_nlos')}`), at the "
                  "fusion estimate, side by side with the perception detector (LiDAR walls, completed by the model "
                  "when `perception.city_model_nlos`) on the same signals:", "",
                  "| detector | precision | recall | flagged | truly NLOS | signals |", "|---|---|---|---|---|---|"]
        for name, m in (("city model", nl.get("city_model")),
                        ("perception (LiDAR + model)", nl.get("perception_same_signals"))):
            if m:
                lines.append(f"| {name} | {_fmt('m', m['precision'])} | {_fmt('m', m['recall'])} | "
                             f"{m['n_flagged']} | {m['n_true']} | {m['n_evaluated']} |")
    return lines


def _percent(v) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def _city_section(city: dict) -> list[str]:
    lines = ["", "## City-model methods (no LiDAR)", "",
             "Each city method against its plain method and against its oracle (the same rules with the "
             "decisions taken at the true position: evaluation only). 2D mean (m); 'reached': the share of "
             "the oracle's gain the causal decisions reach.", "",
             "| method | plain | part | plain (m) | city (m) | ratio | oracle (m) | reached |",
             "|---|---|---|---|---|---|---|---|"]
    for name, row in city["pairs"].items():
        for part in ("all", "inside", "outside"):
            e = row.get(part)
            if not e:
                continue
            lines.append(f"| {name} | {row['plain']} | {part} | {_fmt('m', e['plain_m'])} | "
                         f"{_fmt('m', e['city_m'])} | "
                         f"{'-' if e.get('ratio') is None else format(e['ratio'], '.3f')} | "
                         f"{_fmt('m', e['oracle_m'])} | "
                         f"{_percent(e.get('share_of_oracle_gain'))} |")
    d = city.get("decisions")
    if d:
        lines += ["", f"Decisions of `fgo_city_fixed_lag` (at each epoch's prediction): {d['signals']} signals, "
                  f"{d['excluded']} excluded as blocked by the model, {d['downweighted_unconfirmed']} blocked but "
                  f"not confirmed by their C/N0 (down-weighted), {d['corrected']} corrected."
                  + ("" if d["overlaps_drive"] else " **The model does not overlap the drive**: the city methods "
                     "equal the plain ones.")]
    return lines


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
        pred = {n: m["predicted"] for n, m in methods.items() if m.get("predicted")}
        if pred:
            lines += ["", "States predicted through GNSS outages (no measurement; not in the table above): "
                      + "; ".join(f"`{n}` {p['n']}, mean {_fmt('m', p['h_mean_m'])} m, max "
                                  f"{_fmt('m', p['h_max_m'])} m" for n, p in pred.items()) + "."]
    else:
        lines += ["No ground truth for this dataset: only availability is reported.", "",
                  "| method | availability | epochs |", "|---|---|---|"]
        for name, m in methods.items():
            lines.append(f"| {name} | {_fmt('availability', m.get('availability'))} | {m.get('n_epochs')} |")
    u = methods.get("ukf", {}).get("h_mean_m")
    duel = [(n, methods[n]["h_mean_m"]) for n in ("fusion_batch", "fusion_fixed_lag")
            if methods.get(n, {}).get("h_mean_m") is not None]
    if u is not None and duel:
        lines += ["", "Factor graph against the reference UKF on the same measurements: " + "; ".join(
            f"`{n}` {v:.2f} m vs `ukf` {u:.2f} m ({'better' if v < u else 'WORSE'} by {abs(u - v):.2f} m, "
            f"{100 * abs(u - v) / u:.0f} %)" for n, v in duel) + "."]
    sc = metrics.get("gnss_noise_scale")
    if sc:
        lines += ["", "GNSS noise scale (the pseudorange sigmas times the scale the residuals at each "
                  "navigator's prediction give, `graph.noise_scale`): " + "; ".join(
                      f"`{n}` median {v['median']:.2f} ({v['min']:.2f}-{v['max']:.2f}, below 1 at "
                      f"{100 * v['share_below_1']:.0f} % of {v['epochs']} epochs)" for n, v in sc.items()) + "."]
    nl = metrics.get("nlos")
    if nl:
        lines += ["", "## Perceived-environment NLOS", ""]
        if nl.get("precision") is not None:
            # recall is undefined (None) on a drive with no NLOS signal at all (open sky)
            lines.append(f"NLOS classification against the simulator's labels: precision "
                         f"{_f3(nl['precision'])}, recall {_f3(nl.get('recall'))} ({nl['n_flagged']} flagged, "
                         f"{nl['n_true']} truly NLOS of {nl['n_evaluated']} signals).")
        lines.append(f"{nl['n_corrected']} measurements corrected, {nl['n_excluded']} excluded; "
                     f"{nl['frames_used']} LiDAR frames at {1e3 * nl['seconds_per_frame']:.0f} ms each "
                     "(one frame per GNSS epoch).")
        t2 = metrics.get("nlos_epochs")
        if t2:
            lines += ["", "Only epochs where a correction was applied (Wen et al. Table II). The two "
                      "`_oracle` rows use the simulator's per-signal truth (evaluation only): the "
                      "snapshot without every truly NLOS signal, and `wls_nc` with true excess paths "
                      "for its corrections; where the first is no better than `wls`, no exclusion rule "
                      "can beat `wls` on these epochs:", "",
                      "| method | mean (m) | std (m) | RMS (m) | availability | epochs |", "|---|---|---|---|---|---|"]
            for name, m in t2.items():
                lines.append(f"| {name} | {_fmt('m', m['h_mean_m'])} | {_fmt('m', m['h_std_m'])} | "
                             f"{_fmt('m', m['h_rms_m'])} | {_fmt('availability', m['availability'])} | "
                             f"{m['n_epochs']} |")
    cov = metrics.get("city_model_coverage")
    if cov:
        lines += ["", "## Inside and outside the city model's coverage", "",
                  f"Epochs whose truth lies within {cov['radius_m']:g} m of a modelled building: "
                  f"{100 * cov['share_inside']:.1f} % (the truth only splits the evaluation).", "",
                  "| method | inside: mean (m) | 95th (m) | availability | outside: mean (m) | 95th (m) | "
                  "availability |", "|---|---|---|---|---|---|---|"]
        for name, a in cov["inside"].items():
            b = cov["outside"][name]
            lines.append(f"| {name} | {_fmt('m', a['h_mean_m'])} | {_fmt('m', a['h_p95_m'])} | "
                         f"{_fmt('availability', a['availability'])} | {_fmt('m', b['h_mean_m'])} | "
                         f"{_fmt('m', b['h_p95_m'])} | {_fmt('availability', b['availability'])} |")
    city = metrics.get("city")
    if city:
        lines += _city_section(city)
    fu = metrics.get("fusion")
    if fu:
        lines += _fusion_section(fu)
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
