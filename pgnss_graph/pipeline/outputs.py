"""The run folder: trajectories, ``metrics.json`` (DESIGN section 12), the report and its figures.

Every output is written under a temporary name and renamed, so an interrupted run leaves no
file that looks finished; the run folder's ``trajectories/`` holds exactly this run's methods.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import yaml

from .. import __version__
from ..errors import OutputError
from ..evaluation.metrics import ErrorStats, MatchedErrors, epoch_error_table, error_stats, fixes_of, match
from ..io.solution_files import check_writable_folder, write_epoch_errors, write_json
from ..methods import NLOS_ORACLES
from ..navigation.nlos import decisions_per_record
from .stages import Stages

log = logging.getLogger("pgnss_graph.run")

#: online methods (causal) and offline ones (they look ahead), as the report states them
ONLINE = ("fgo_fixed_lag", "fgo_fixed_lag_filter", "fusion_fixed_lag", "fusion_fixed_lag_filter", "ukf",
          "fgo_city_fixed_lag", "fgo_city_fixed_lag_filter", "wls_city")
OFFLINE = ("fgo_batch", "fgo_batch_raw", "fusion_batch", "fgo_city_batch", "ukf_smoothed")
#: evaluation only: decisions taken at the true position
ORACLE = ("wls_city_oracle", "fgo_city_fixed_lag_oracle", "fgo_city_batch_oracle")


#: what a run writes into its folder, and clears from a previous run's folder it reuses
RUN_FILES = ("metrics.json", "report.md", "calibration_matches.npz")
RUN_SUBFOLDERS = {"trajectories": ("*.csv", "*.tum"), "plots": ("*.png",)}


def is_run_folder(d: Path) -> bool:
    """A folder a previous ``pgnss run`` wrote: its ``config.yaml`` is a resolved run configuration."""
    cfg = Path(d) / "config.yaml"
    if not cfg.is_file():
        return False
    try:
        data = yaml.safe_load(cfg.read_text())
    except (yaml.YAMLError, OSError, UnicodeDecodeError):
        return False
    return isinstance(data, dict) and {"dataset", "methods"} <= set(data)


def check_run_folder(out: str | Path, flag: str | None = None) -> Path:
    """Raise :class:`OutputError` unless ``out`` can be a run folder: writable (or creatable), and
    empty or a previous run folder. Nothing is written."""
    out = Path(out)
    check_writable_folder(out, flag)
    if out.is_dir() and any(out.iterdir()) and not is_run_folder(out):
        raise OutputError(out, "exists, is not empty and is not a run folder (no config.yaml of a "
                               "run): choose another folder", flag)
    return out


def prepare_run_folder(out: str | Path, flag: str | None = None) -> Path:
    """Create the run folder, or clear a previous run's own outputs from it (its metrics, report,
    trajectories and plots, never other files) so that nothing stale survives this run."""
    out = check_run_folder(out, flag)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(out, f"cannot create the run folder ({exc.strerror})", flag) from None
    if is_run_folder(out):
        stale = [out / n for n in RUN_FILES] + list(out.glob(".*.part"))
        for sub, patterns in RUN_SUBFOLDERS.items():
            for pat in patterns + (".*.part",):
                stale += list((out / sub).glob(pat))
        for f in stale:
            if f.is_file():
                f.unlink()
        if stale:
            log.info("%s: cleared the previous run's outputs", out)
    return out


def _round(v) -> float | None:
    return None if v is None or not np.isfinite(v) else round(float(v), 4)


class RunOutputs:
    """Writes a run folder from the stages' results."""

    def __init__(self, st: Stages, out: Path) -> None:
        self.st = st
        self.out = out
        self.cfg = st.cfg
        self.data = st.data
        self.plots_dir = out / "plots"
        self.match_errors: dict = {}
        self.matched: dict[str, MatchedErrors] = {}
        self._signal_truth = None

    def write(self) -> tuple[dict[str, ErrorStats], dict]:
        st, data, out = self.st, self.data, self.out
        tdir = out / "trajectories"
        tdir.mkdir(parents=True, exist_ok=True)
        for old in list(tdir.glob("*.csv")) + list(tdir.glob("*.tum")):
            if old.stem not in st.results:
                old.unlink()  # a reused run folder keeps no stale method
        stats: dict[str, ErrorStats] = {}
        matched: dict[str, MatchedErrors] = {}
        methods_json = {}
        frame = data.frame
        for name, r in st.results.items():
            r.to_csv(tdir / f"{name}.csv")
            if frame is not None:
                r.to_tum(tdir / f"{name}.tum", frame)
            lat = r.latency_s
            entry = {"runtime_s": round(float(r.runtime_s), 4) if np.isfinite(r.runtime_s) else 0.0,
                     "epoch_latency_p95_ms": (round(float(np.nanpercentile(lat, 95)) * 1e3, 3)
                                              if lat is not None and np.isfinite(lat).any() else None),
                     "online": name in ONLINE or name in ("ls", "wls", "dgnss", "wls_nc")}
            if name in ORACLE:
                entry["oracle"] = True  # uses the truth: evaluation only
            if lat is not None and np.isfinite(lat).any():
                entry["epoch_latency_p50_ms"] = round(float(np.nanpercentile(lat, 50)) * 1e3, 3)
            if data.truth is not None:
                # the main figures are those of the GNSS fixes; states predicted through an
                # outage (no measurement) are reported on their own, so availability stays
                # comparable with a snapshot solver and with RTKLIB
                predicted = r.status_words() == "predicted"
                mm = match(fixes_of(r), data.truth)
                s = error_stats(mm)
                stats[name], matched[name] = s, mm
                entry.update({k: _round(getattr(s, k)) for k in (
                    "h_mean_m", "h_std_m", "h_rms_m", "h_p50_m", "h_p95_m", "h_max_m", "v_rms_m",
                    "availability")})
                entry["n_epochs"] = s.n_epochs
                if predicted.any():
                    sp = error_stats(match(fixes_of(r, predicted=True), data.truth))
                    entry["predicted"] = {"n": int(predicted.sum()), "h_mean_m": _round(sp.h_mean_m),
                                          "h_max_m": _round(sp.h_max_m)}
            else:
                entry["availability"] = round(float(np.mean(r.available)), 4)
                entry["n_epochs"] = int(len(r))
            methods_json[name] = entry
        if matched:
            # per epoch, for comparisons on the epochs two methods share (a filter's static
            # start leaves out the hardest epochs: its own mean is over easier ones)
            write_epoch_errors(out / "errors.csv", *epoch_error_table(matched))
        else:
            (out / "errors.csv").unlink(missing_ok=True)
        nlos_block, table2 = self._nlos(matched)
        metrics = {"dataset": data.name, "truth": data.truth_label if data.truth is not None else None,
                   "complete": not st.errors, "errors": dict(st.errors), "methods": methods_json,
                   "nlos": nlos_block, "pgnss_graph": __version__,
                   "causality": {"online": [n for n in methods_json if methods_json[n]["online"]],
                                 "offline_look_ahead": [n for n in methods_json if not methods_json[n]["online"]
                                                        and n not in ORACLE],
                                 "oracle_uses_truth": [n for n in methods_json if n in ORACLE]}}
        if table2:
            metrics["nlos_epochs"] = table2
        cov = self._coverage(matched)
        if cov:
            metrics["city_model_coverage"] = cov
        city = self._city(metrics)
        if city:
            metrics["city"] = city
        self.matched = matched
        scales = _noise_scale_block(st.navigators)
        if scales:
            metrics["gnss_noise_scale"] = scales
        fusion_block, fusion_plots = self._fusion()
        if fusion_block:
            metrics["fusion"] = fusion_block
        write_json(out / "metrics.json", metrics)  # NaN (a method without a fix) -> null
        plots: list[Path] = []
        if self.cfg.plots and matched:
            plots = self._plots(matched)
        if self.cfg.plots and "fgo" in st.navigators and st.navigators["fgo"].lidar is not None:
            plots += self._skyplots()
        if self.cfg.plots and "city" in st.navigators:
            plots += self._city_skyplots(st.navigators["city"])
        plots += fusion_plots
        from ..evaluation.report import write_report

        write_report(out / "report.md", data.name, metrics, stats, plots, data.truth_label)
        return stats, metrics

    def _coverage(self, matched: dict[str, MatchedErrors], radius_m: float = 30.0) -> dict:
        """Every method's errors at the epochs whose truth lies within ``radius_m`` of a modelled
        building and at the others (a real model covers part of a drive; only the evaluation
        uses the truth)."""
        d = self.data
        if not matched or not d.footprints or d.truth is None or d.frame is None:
            return {}
        from ..evaluation.coverage import coverage_mask, split

        out = {"radius_m": radius_m, "inside": {}, "outside": {}}
        for name, mm in matched.items():
            mask = coverage_mask(mm, d.truth, d.frame, d.footprints, radius_m)
            out.setdefault("share_inside", round(float(mask.mean()), 4) if mask.size else 0.0)
            for key, part in zip(("inside", "outside"), split(mm, mask)):
                s = error_stats(part)
                out[key][name] = {k: _round(getattr(s, k)) for k in ("h_mean_m", "h_p95_m", "availability")}
                out[key][name]["n_epochs"] = s.n_epochs
        return out

    # -- NLOS -----------------------------------------------------------------------------------
    def signal_truth(self):
        """The simulator's per-signal truth matched to the rover records (read once), or None."""
        d = self.data
        if self._signal_truth is None and d.satellites_csv is not None and Path(d.satellites_csv).exists():
            from ..analysis.signal_truth import signal_truth

            self._signal_truth = signal_truth(d.satellites_csv, self.st.gnss().rover)
        return self._signal_truth

    def truth_nlos(self):
        """(n_records,) the true NLOS labels (``evaluation.nlos_metrics.truth_labels``), or None."""
        sig = self.signal_truth()
        return None if sig is None else sig.nlos

    def _nlos(self, matched) -> tuple[dict | None, dict]:
        """NLOS scores of the ``fgo_fixed_lag`` navigator's decisions against the simulator's
        labels, and the errors on corrected epochs only (Wen et al. Table II)."""
        nav = self.st.navigators.get("fgo")
        if nav is None or nav.lidar is None:
            return None, {}
        from ..evaluation.nlos_metrics import nlos_scores

        rc = self.st.gnss().rover
        pr = decisions_per_record(nav.records, rc.pr_m.size)
        lid = nav.lidar
        block = {"frames_used": int(sum(1 for r in nav.records if r.lidar is not None)),
                 "seconds_per_frame": round(float(np.mean(nav.front_end_s)) if nav.front_end_s else 0.0, 4),
                 "n_corrected": int(np.sum(pr.action == "corrected")),
                 "n_excluded": int(np.sum(pr.action == "excluded")),
                 "decided_at": "predicted pose (causal)",
                 "cn0_envelope_signals": int(nav.decider.envelope.n_added)}
        if getattr(lid, "seconds_per_frame", None) is not None:
            block["odometry_seconds_per_frame"] = _round(lid.seconds_per_frame)
        tn = self.truth_nlos()
        if tn is not None:
            block.update(nlos_scores(pr.nlos, tn, pr.evaluated))
        from ..gnss.time import gps_seconds

        corrected = np.zeros(rc.n_epochs, bool)
        corrected[rc.epoch[pr.action == "corrected"]] = True
        corrected_t = gps_seconds(rc.epoch_week, rc.epoch_tow_s)[corrected]
        table2 = {}
        on_corrected = dict(matched)
        if tn is not None and "wls_nc" in matched and self.data.truth is not None:
            on_corrected.update(self._nlos_oracles(pr, tn))
        for name, mm in on_corrected.items():
            sel = np.isin(np.round(mm.t_gps_s), np.round(corrected_t))
            if np.any(sel):
                s = error_stats(MatchedErrors(mm.t_gps_s[sel], mm.err_enu_m[sel], mm.available[sel]))
                table2[name] = {k: _round(getattr(s, k)) for k in ("h_mean_m", "h_std_m", "h_rms_m", "availability")}
                table2[name]["n_epochs"] = s.n_epochs
        return block, table2

    def _nlos_oracles(self, pr, truth_nlos: np.ndarray) -> dict[str, MatchedErrors]:
        """``wls_exclude_true_nlos_oracle``: the snapshot WLS without every truly NLOS signal the
        navigator decided on (with ``wls_nc``'s geometry rescue); ``wls_nc_true_excess_oracle``:
        ``wls_nc``'s decisions with each correction replaced by the simulator's true excess path.
        Whether ``wls_nc``'s bound can be met at all there: where the first is no better than
        ``wls``, no exclusion rule can meet it."""
        st, d = self.st, self.data
        restore = self.cfg.perception.wls_nc_restore
        out = {}
        var = np.where(truth_nlos & pr.evaluated, np.inf, 0.0)
        out[NLOS_ORACLES[0]] = st.snapshot_decided(NLOS_ORACLES[0], np.zeros(var.size), var, restore)
        sig = self.signal_truth()
        corr = pr.action == "corrected"
        excess = np.where(corr, np.nan_to_num(sig.excess_m), pr.excess_m)
        out[NLOS_ORACLES[1]] = st.snapshot_decided(NLOS_ORACLES[1], excess, pr.extra_var_m2, restore)
        return {k: match(v, d.truth) for k, v in out.items()}

    def _skyplots(self) -> list[Path]:
        from ..evaluation.plots import skyplot

        nav = self.st.navigators["fgo"]
        recs = [r for r in nav.records if r.decisions is not None and r.decisions.edges is not None]
        if not recs:
            return []
        self.plots_dir.mkdir(exist_ok=True)
        order = sorted(recs, key=lambda r: -int(np.sum(r.decisions.action != "los")))
        chosen = sorted(order[: self.cfg.perception.skyplots], key=lambda r: r.k)
        tn = self.truth_nlos()
        out = []
        for r in chosen:
            v = r.decisions
            truth = tn[v.rec_index] if tn is not None else None
            out.append(skyplot(v, self.plots_dir / f"skyplot_epoch{r.k:04d}.png",
                               f"{self.data.name}: epoch {r.k}, top edges and decisions (at the prediction)", truth))
        return out

    #: each city method, the plain method it is measured against
    CITY_PAIRS = (("wls_city", "wls"), ("fgo_city_fixed_lag", "fgo_fixed_lag"), ("fgo_city_batch", "fgo_batch"))

    def _city(self, metrics: dict) -> dict:
        """The city methods against their plain methods and their oracles (2D mean, whole drive
        and inside / outside the model's coverage): ratio city / plain, and the share of the
        oracle's gain reached, (plain - city) / (plain - oracle); with the city navigator's
        decisions counted."""
        nav = self.st.navigators.get("city")
        methods = metrics["methods"]
        cov = metrics.get("city_model_coverage", {})
        out: dict = {"pairs": {}}
        for c, p in self.CITY_PAIRS:
            if c not in methods or p not in methods:
                continue
            row = {}
            parts = (("all", methods), ("inside", cov.get("inside", {})), ("outside", cov.get("outside", {})))
            for part, table in parts:
                if c not in table or p not in table:
                    continue
                vc, vp = table[c].get("h_mean_m"), table[p].get("h_mean_m")
                vo = table.get(c + "_oracle", {}).get("h_mean_m")
                e = {"plain_m": vp, "city_m": vc, "oracle_m": vo}
                if vc is not None and vp:
                    e["ratio"] = _round(vc / vp)
                    if vo is not None and abs(vp - vo) > 1e-6:
                        e["share_of_oracle_gain"] = _round((vp - vc) / (vp - vo))
                row[part] = e
            out["pairs"][c] = {"plain": p, **row}
        if nav is not None:
            acts = [r.decisions.action for r in nav.records if r.decisions is not None and r.decisions.sat.size]
            a = np.concatenate(acts) if acts else np.zeros(0, str)
            out["decisions"] = {"signals": int(a.size), "excluded": int(np.sum(a == "model_blocked")),
                                "downweighted_unconfirmed": int(np.sum(a == "downweighted")),
                                "corrected": int(np.sum(a == "corrected")),
                                "overlaps_drive": bool(self.st.city_model_overlaps())}
        return out if out["pairs"] else {}

    def _city_skyplots(self, nav, radius_m: float = 150.0) -> list[Path]:
        """Skyplots of the city navigator's busiest epochs: the model's building top edges
        (walls within ``radius_m``) from the antenna it cast from, each satellite's decision."""
        import dataclasses

        from ..evaluation.plots import skyplot
        from ..perception.skyplot import top_edges

        city = nav.decider.city
        recs = [r for r in nav.records if r.decisions is not None and r.decisions.antenna_enu_m is not None
                and r.decisions.sat.size]
        if city is None or not recs or not self.cfg.perception.skyplots:
            return []
        self.plots_dir.mkdir(exist_ok=True)
        # the epochs where the model blocks most signals
        order = sorted(recs, key=lambda r: (-int(np.sum(r.decisions.model_blocked)), r.k))
        w = city.walls
        out = []
        for r in sorted(order[: self.cfg.perception.skyplots], key=lambda r: r.k):
            v = r.decisions
            a = np.asarray(v.antenna_enu_m, float)
            mid = 0.5 * (w.p0 + w.p1)
            near = np.hypot(*(mid - a[:2]).T) <= radius_m
            walls = dataclasses.replace(w, **{f.name: getattr(w, f.name)[near] for f in dataclasses.fields(w)})
            n_b = int(np.sum(v.model_blocked))
            out.append(skyplot(dataclasses.replace(v, edges=top_edges(walls, a)),
                               self.plots_dir / f"city_skyplot_epoch{r.k:04d}.png",
                               f"{self.data.name}: epoch {r.k}\ncity model top edges (from the prediction), "
                               f"{n_b} signals blocked"))
        return out

    # -- fusion ---------------------------------------------------------------------------------
    def _fusion(self) -> tuple[dict | None, list[Path]]:
        """The LiDAR front end's own figures: odometry, city-model matches (errors and NEES
        against the truth), ray-cast NLOS against the simulator's labels, next to the LiDAR's."""
        st = self.st
        nav = st.navigators.get("fusion")
        if nav is None:
            return None, []
        from scipy.spatial.transform import Rotation

        from ..evaluation.fusion_metrics import match_errors, match_summary, odometry_errors, truth_body_enu

        data, frame = self.data, self.data.frame
        rec = st.recording()
        rels = [r.odometry for r in nav.records if r.odometry is not None]
        n_ep = len(nav.records)
        block: dict = {"pseudorange_mode": st.fusion_graph_settings().pseudorange_mode.value,
                       "city_model_nlos": self.cfg.fusion.city_model_nlos.value,
                       "odometry": {"frames_registered": int(rec.t_ref_s.size), "frames_skipped": len(rec.skipped),
                                    "seconds_per_frame": _round(rec.seconds_per_frame),
                                    "relative_poses": len(rels), "epochs": n_ep},
                       "matching": {}}
        block["odometry"].update(_odometry_gate_block(nav, st.navigators.get("ukf")))
        secs = [r.prior.seconds for r in nav.records if r.prior is not None]
        if secs:
            block["matching"]["seconds_per_match"] = round(float(np.mean(secs)), 4)
        from ..analysis.comparison import rejection_reasons

        priors_by = {"fusion_fixed_lag": {r.k: r.prior for r in nav.records if r.prior is not None}}
        if "fusion_batch" in st.navigators:
            priors_by["fusion_batch"] = st.navigators["fusion_batch"].priors
        if "ukf" in st.navigators:
            priors_by["ukf"] = {r.k: r.prior for r in st.navigators["ukf"].records if r.prior is not None}
        ref_name = next((n for n in ("fusion_batch", "fusion_fixed_lag") if n in st.results), None)
        plots: list[Path] = []
        errs = {}
        body = None
        if ref_name is not None:
            r = st.results[ref_name]
            if r.quat_xyzw is not None and len(r) == n_ep:
                q = np.where(np.isfinite(r.quat_xyzw), r.quat_xyzw, [0.0, 0.0, 0.0, 1.0])
                R = Rotation.from_quat(q).as_matrix()
                body = r.body_enu_m
                tb = (truth_body_enu(data.truth, r.t_gps_s, frame, R, data.lever_arm_m)
                      if data.truth is not None else None)
                if tb is not None:
                    block["odometry"].update(odometry_errors(rels, tb, R))
                for name, pri in priors_by.items():
                    ent = {"n_attempted": len(pri), "n_accepted": int(sum(pm.ok for pm in pri.values())),
                           "rejected": rejection_reasons(pri.values())}
                    if tb is not None:
                        me = match_errors(pri, r.t_gps_s, tb)
                        errs[name] = me
                        ent.update(match_summary(me))
                    block["matching"][name] = ent
                self.match_errors = errs
                if self.cfg.plots:
                    plots += self._fusion_plots(priors_by, body, ref_name, errs)
        tn = self.truth_nlos()
        if tn is not None:
            from ..evaluation.nlos_metrics import nlos_scores

            rc = st.gnss().rover
            pf = decisions_per_record(nav.records, rc.pr_m.size)
            cm = {"city_model": nlos_scores(pf.model_blocked, tn, pf.evaluated)}
            fgo = st.navigators.get("fgo")
            if fgo is not None and fgo.lidar is not None:
                pg = decisions_per_record(fgo.records, rc.pr_m.size)
                cm["perception_same_signals"] = nlos_scores(pg.nlos, tn, pf.evaluated & pg.evaluated)
            block["nlos_by_ray_casting"] = cm
        return block, plots

    def _fusion_plots(self, priors_by, body_enu, ref_name, errs) -> list[Path]:
        from ..evaluation.plots import nees_over_time, priors_over_map

        data = self.data
        self.plots_dir.mkdir(exist_ok=True)
        out = []
        pri = priors_by.get(ref_name) or next(iter(priors_by.values()), {})
        acc = [pm for pm in pri.values() if pm.ok]
        if acc:
            truth_enu = (data.frame.to_enu(data.truth.pos_ecef_m[data.truth.available])
                         if data.truth is not None and not data.truth.static else None)
            out.append(priors_over_map(np.array([pm.p_body_enu_m for pm in acc]),
                                       np.array([pm.cov_enu_m2 for pm in acc]),
                                       self.plots_dir / "city_model_priors.png",
                                       data.footprints_xy, body_enu, truth_enu, ref_name,
                                       f"{data.name}: city-model priors ({ref_name})",
                                       every=self.cfg.fusion.plots_every))
        vs = [r.odometry_verdict for r in self.st.navigators["fusion"].records if r.odometry_verdict is not None]
        if vs and self.matched:
            from ..evaluation.plots import odometry_over_time

            shown = {n: self.matched[n] for n in ("fgo_fixed_lag_filter", "fusion_fixed_lag_filter", "ukf")
                     if n in self.matched}
            gate = self.st.navigators["fusion"].odometry_gate
            t_of = {r.k: r.epoch.t_s for r in self.st.navigators["fusion"].records}
            out.append(odometry_over_time(
                shown, np.array([t_of[v.k] for v in vs]), np.array([v.degeneracy for v in vs]),
                np.array([v.nis for v in vs]), [v.status for v in vs], gate.threshold, gate.degenerate_below,
                self.plots_dir / "odometry_gate.png",
                f"{data.name}: LiDAR odometry, registration degeneracy and gate (fusion_fixed_lag)"))
        me = errs.get(ref_name)
        if me is not None and np.any(me.usable):
            u = me.usable
            out.append(nees_over_time(me.t_s[u], me.nees[u], self.plots_dir / "city_model_nees.png",
                                      title=f"{data.name}: city-model match NEES ({ref_name})"))
        return out

    def _plots(self, matched) -> list[Path]:
        from ..evaluation.plots import error_cdf, error_over_time, trajectories_over_map

        data, res = self.data, self.st.results
        self.plots_dir.mkdir(exist_ok=True)
        pdir = self.plots_dir
        paths = [error_over_time(matched, pdir / "error_over_time.png", f"{data.name}: horizontal error"),
                 error_cdf(matched, pdir / "error_cdf.png", f"{data.name}: error CDF")]
        duel = {n: matched[n] for n in ("ukf", "ukf_smoothed", "fusion_fixed_lag_filter", "fusion_fixed_lag",
                                        "fusion_batch") if n in matched}
        if "ukf" in duel and len(duel) > 1:
            # the filter the graph must beat, on the same measurements
            paths += [error_over_time(duel, pdir / "ukf_vs_graph_error.png", f"{data.name}: UKF vs factor graph"),
                      error_cdf(duel, pdir / "ukf_vs_graph_cdf.png", f"{data.name}: UKF vs factor graph")]
        if data.frame is not None:
            tracks = {n: r.enu_m(data.frame)[r.available] for n, r in res.items()}
            truth_enu = (data.frame.to_enu(data.truth.pos_ecef_m[data.truth.available])
                         if data.truth is not None else None)
            paths.append(trajectories_over_map(tracks, pdir / "trajectories.png", data.footprints_xy,
                                               truth_enu, f"{data.name}: trajectories"))
        return paths


def _noise_scale_block(navigators: dict) -> dict:
    """Per online navigator, the pseudorange sigmas' scale over its epochs (``gnss.noise_scale``)."""
    names = {"fgo": "fgo_fixed_lag", "fusion": "fusion_fixed_lag", "city": "fgo_city_fixed_lag", "ukf": "ukf"}
    out = {}
    for key, name in names.items():
        ns = getattr(navigators.get(key), "noise_scale", None)
        if ns is None or not ns.s.enabled or not ns.history:
            continue
        v = np.array([x for _, x in ns.history], float)
        out[name] = {"median": _round(np.median(v)), "p05": _round(np.percentile(v, 5)), "min": _round(v.min()),
                     "max": _round(v.max()), "share_below_1": _round(float(np.mean(v < 1.0))),
                     "epochs": int(v.size)}
    return out


def _odometry_gate_block(nav, ukf) -> dict:
    """The odometry gate's counts per navigator and the registrations' degeneracy."""
    out: dict = {"gate": {"fusion_fixed_lag": nav.odometry_gate.summary()}}
    if ukf is not None and getattr(ukf, "odometry_gate", None) is not None:
        out["gate"]["ukf"] = ukf.odometry_gate.summary()
    deg = np.array([v.degeneracy for v in nav.odometry_gate.verdicts], float)
    if deg.size:
        out["degeneracy"] = {"min": _round(deg.min()), "p05": _round(np.percentile(deg, 5)),
                             "median": _round(np.median(deg)),
                             "degenerate_intervals": int(sum(v.degenerate for v in nav.odometry_gate.verdicts)),
                             "degenerate_below": nav.odometry_gate.degenerate_below}
    return out


__all__ = ["RunOutputs", "ONLINE", "OFFLINE", "ORACLE", "check_run_folder", "prepare_run_folder", "is_run_folder"]
