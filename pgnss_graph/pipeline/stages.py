"""The stages of ``pgnss run``, each a function of the data set and the configuration.

=================  ==========================================================================
stage              what it runs
=================  ==========================================================================
snapshot           ``ls``, ``wls``, ``dgnss``: one epoch at a time
gnss               GNSS events (causal epochs) shared by every estimator
lidar              one live LiDAR pass (KISS-ICP, walls, scans, features), recorded and cached
online             the navigators: ``fgo_fixed_lag`` (GNSS factors, LiDAR NLOS decisions),
                   ``fusion_fixed_lag`` (+ odometry, city-model priors, ray-cast elimination),
                   ``ukf`` (the reference filter on the fusion's front end); causal
snapshot NLOS      ``wls_nc``: the snapshot solver with the ``fgo_fixed_lag`` navigator's
                   decisions (each made at that epoch's predicted pose)
city               ``fgo_city_fixed_lag`` (GNSS factors, the city model's ray-cast decisions
                   at the prediction, no LiDAR), ``wls_city`` (the snapshot solver with them),
                   ``fgo_city_batch``; with a truth, each also with the decisions taken at the
                   true position (``<method>_oracle``, evaluation only)
offline            ``fgo_batch``, ``fusion_batch``: batch solves on a navigator's records,
                   re-deciding at the smoothed poses (they look ahead)
=================  ==========================================================================

A stage that fails raises :class:`~pgnss_graph.errors.PgnssError`; the run records it against
the methods that needed it and goes on.
"""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..config import Method, RunConfig
from ..methods import CITY_METHODS
from ..errors import PgnssError
from ..estimators.batch import solve_batch
from ..estimators.settings import PseudorangeMode
from ..frames import EnuFrame
from ..gnss.dgnss import dgnss
from ..gnss.spp import SnapshotSolution, SppConfig, solve_snapshot
from ..navigation.batch import OfflineBatch
from ..navigation.lidar import LidarProducts, LidarRecording, LiveLidar, RecordedLidar
from ..navigation.navigator import Navigator
from ..navigation.settings import NavigatorSettings
from ..navigation.sources import GnssInputs, gnss_inputs, replay
from ..navigation.ukf import UkfNavigator
from ..trajectory import Trajectory
from .dataset import Dataset, Progress, cache_dir, code_digest

log = logging.getLogger("pgnss_graph.run")

SNAPSHOT = (Method.LS, Method.WLS, Method.DGNSS)
NEEDS_WLS = (Method.WLS_NC, Method.FGO_BATCH, Method.FGO_FIXED_LAG, Method.FUSION_BATCH,
             Method.FUSION_FIXED_LAG, Method.UKF) + CITY_METHODS
FUSION = (Method.FUSION_BATCH, Method.FUSION_FIXED_LAG, Method.UKF)


def dataset_imu_grade(sim_dir: Path | None) -> str:
    """The IMU grade a simulated data set was made with (its resolved ``scenario.yaml``)."""
    import yaml

    if sim_dir is None:
        raise PgnssError("ukf.imu_grade 'dataset' needs a simulated data set: name the grade "
                         "(consumer, automotive, tactical) or set the noise figures")
    path = Path(sim_dir) / "scenario.yaml"
    try:
        grade = (yaml.safe_load(path.read_text()) or {}).get("imu", {}).get("grade")
    except (OSError, yaml.YAMLError) as exc:
        raise PgnssError(f"{path}: cannot read the data set's IMU grade ({exc})") from None
    if not grade:
        raise PgnssError(f"{path}: no imu.grade")
    return str(grade)


def snapshot_trajectory(sol: SnapshotSolution, name: str, runtime_s: float, status: str = "fix") -> Trajectory:
    return Trajectory(sol.week * 604800.0 + sol.tow_s, sol.pos_ecef_m, sol.available, source=name,
                      status=np.where(sol.available, status, "unavailable"), n_sat=sol.n_sat, hdop=sol.hdop,
                      runtime_s=runtime_s)


@dataclass
class Stages:
    """The run's shared state, filled stage by stage (each computed once, on demand)."""

    cfg: RunConfig
    data: Dataset
    progress: Progress
    results: dict[str, Trajectory] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    navigators: dict[str, object] = field(default_factory=dict)
    _gnss: GnssInputs | None = None
    _recording: LidarRecording | None = None
    _wls: SnapshotSolution | None = None

    # -- snapshot ---------------------------------------------------------------------------
    def spp_config(self, method: str) -> SppConfig:
        s = self.cfg.snapshot
        return SppConfig.for_method(method, elev_mask_deg=s.elev_mask_deg, cn0_mask_dbhz=s.cn0_mask_dbhz,
                                    sigma0_m=s.sigma0_m)

    def snapshot(self, m: Method) -> Trajectory:
        d = self.data
        t0 = time.perf_counter()
        g = self.gnss_raw()
        x0 = d.rover.header.approx_pos_ecef_m
        if m == Method.DGNSS:
            if g["base"] is None:
                raise PgnssError("no base station in this dataset")
            sol = dgnss(g["rover"], g["base"], d.base_pos_ecef_m, self.spp_config("dgnss"), d.nav, x0_ecef_m=x0)
            return snapshot_trajectory(sol, m.value, time.perf_counter() - t0, "dgnss")
        if m == Method.WLS:
            return snapshot_trajectory(self.wls(), m.value, time.perf_counter() - t0)
        sol = solve_snapshot(g["rover"], self.spp_config(m.value), d.nav, x0_ecef_m=x0, method=m.value)
        return snapshot_trajectory(sol, m.value, time.perf_counter() - t0)

    def gnss_raw(self) -> dict:
        if not hasattr(self, "_raw"):
            from ..gnss.observables import code_observables
            from ..gnss.pipeline import check_nav_coverage

            d = self.data
            rc = code_observables(d.rover, d.nav, d.systems)
            check_nav_coverage(d.rover, d.nav, rc)
            bc = code_observables(d.base, d.nav, d.systems) if d.base is not None else None
            self._raw = {"rover": rc, "base": bc}
        return self._raw

    def wls(self) -> SnapshotSolution:
        if self._wls is None:
            d = self.data
            self._wls = solve_snapshot(self.gnss_raw()["rover"], self.spp_config("wls"), d.nav,
                                       x0_ecef_m=d.rover.header.approx_pos_ecef_m, method="wls")
        return self._wls

    # -- GNSS events ------------------------------------------------------------------------
    def gnss(self) -> GnssInputs:
        if self._gnss is None:
            d = self.data
            wls = self.wls()
            if not np.any(wls.available):
                raise PgnssError("no epoch has a snapshot fix to start from")
            raw = self.gnss_raw()
            self._gnss = gnss_inputs(d.rover, d.nav, d.systems, self.cfg.graph, base=d.base,
                                     base_pos_ecef_m=d.base_pos_ecef_m, rover_code=raw["rover"],
                                     base_code=raw["base"], wls=wls)
            if d.frame is None:
                d.frame = EnuFrame.at(wls.pos_ecef_m[np.nonzero(wls.available)[0][0]])
        return self._gnss

    # -- LiDAR ------------------------------------------------------------------------------
    def perception_on(self) -> bool:
        p = self.cfg.perception
        if p.enabled and not self.data.has_lidar:
            raise PgnssError("perception.enabled is true but the dataset has no LiDAR bag")
        return self.data.has_lidar if p.enabled is None else bool(p.enabled)

    def perception_on_safe(self) -> bool:
        try:
            return self.perception_on()
        except PgnssError:
            return False

    def fusion_unavailable(self) -> str:
        d, f = self.data, self.cfg.fusion
        why = ""
        if not d.has_lidar:
            why = "no LiDAR in this dataset (fusion needs a bag, KITTI folder or PCD files)"
        elif not d.footprints:
            why = "no city model in this dataset (fusion needs dataset.city_model)"
        if why and f.enabled:
            raise PgnssError(f"fusion.enabled is true but {why}")
        return why if f.enabled is not False else "fusion.enabled is false"

    def recording(self) -> LidarRecording:
        """One live LiDAR pass over the data (cached by the frames, settings and epochs)."""
        if self._recording is None:
            self._recording = self._record_lidar()
        return self._recording

    def _record_lidar(self) -> LidarRecording:
        from ..perception.segmentation import SegmentationConfig
        from ..perception.surfaces import SurfaceConfig

        d, f = self.data, self.cfg.fusion
        t_ep = self.gnss().t_s
        src = Path(d.lidar_path)
        files = sorted(src.rglob("*")) if src.is_dir() else [src]
        stamp = "|".join(f"{q.name}:{q.stat().st_size}:{int(q.stat().st_mtime)}" for q in files if q.is_file())
        key = hashlib.sha256((stamp + f.odometry.model_dump_json() + f.features.model_dump_json()
                              + d.lidar_topic + str(d.lidar_rate_hz) + repr(d.T_body_lidar.tolist())
                              + hashlib.sha256(np.round(t_ep, 3).tobytes()).hexdigest()
                              + __version__ + code_digest(LIDAR_SOURCES)).encode()).hexdigest()[:16]
        path = cache_dir() / "lidar" / f"{key}.pkl"
        if path.exists():
            try:
                with open(path, "rb") as fh:
                    rec = pickle.load(fh)
                log.info("reusing the LiDAR pass in %s", path)
                return rec
            except Exception as exc:  # a damaged cache is recomputed, never trusted
                log.warning("LiDAR cache %s unreadable (%s); recomputing", path, exc)
        live = LiveLidar(d.T_body_lidar, f.odometry, LidarProducts(walls=True, scan=True), f.features,
                         (SegmentationConfig(), SurfaceConfig()))
        n_expected = int((t_ep[-1] - t_ep[0] + 1.0) * d.lidar_rate_hz) if t_ep.size else None
        self.progress("lidar pass", 0.0)
        rec = LidarRecording.record(d.lidar_events(), t_ep, live,
                                    progress=lambda x: self.progress("lidar pass", x), n_expected=n_expected)
        if rec.t_ref_s.size < 2:
            raise PgnssError(f"{src}: LiDAR odometry registered {rec.t_ref_s.size} frames; "
                             + (rec.skipped[0] if rec.skipped else "no frames"))
        for line in rec.skipped[:5]:
            log.warning("odometry: %s", line)
        path.parent.mkdir(parents=True, exist_ok=True)
        # a temporary name of this process's own: two processes recording the same pass (sweep
        # cells on one data set) must not write into one file, nor rename it from under each other
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".part", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                pickle.dump(rec, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return rec

    # -- online -----------------------------------------------------------------------------
    def fusion_graph_settings(self):
        f = self.cfg.fusion
        mode = f.pseudorange_mode or (PseudorangeMode.DOUBLE_DIFFERENCE if self.data.base is not None
                                      else PseudorangeMode.UNDIFFERENCED)
        return self.cfg.graph.model_copy(update={"pseudorange_mode": mode})

    def navigator_settings(self, kind: str) -> NavigatorSettings:
        """Settings of the ``fgo``, ``city`` or ``fusion`` navigator. ``fgo`` uses the city model
        only to complete its LiDAR: without LiDAR it is GNSS alone, what the city methods are
        measured against."""
        cfg = self.cfg
        opts = cfg.navigator.model_dump()
        if kind == "fusion":
            return NavigatorSettings.fusion_of(self.fusion_graph_settings(), cfg.perception, cfg.fusion, **opts)
        if kind == "city":
            return NavigatorSettings.city_of(cfg.graph, cfg.perception, cfg.city,
                                             city_model_nlos=self.city_model_overlaps(), **opts)
        return NavigatorSettings.gnss(cfg.graph, cfg.perception, city_model_nlos=self.perception_on_safe(), **opts)

    def city_model_overlaps(self, radius_m: float = 100.0) -> bool:
        """Whether any snapshot fix lies within ``radius_m`` of a modelled building (else a
        warning, once: the city methods then equal the plain ones). Raises without a model."""
        d = self.data
        if not d.footprints:
            raise PgnssError("no city model in this dataset (the city methods need dataset.city_model)")
        if not hasattr(self, "_overlap"):
            from ..evaluation.coverage import near_buildings

            w = self.wls()
            ok = w.available & np.isfinite(w.pos_ecef_m).all(axis=1)
            self.gnss()  # the frame
            xy = d.frame.to_enu(w.pos_ecef_m[ok])[:, :2] if ok.any() else np.zeros((0, 2))
            self._overlap = bool(near_buildings(xy, d.footprints, radius_m).any())
            if not self._overlap:
                log.warning("%s: the city model does not overlap the drive (no snapshot fix within %.0f m of "
                            "its %d buildings); the city methods equal the plain ones",
                            self.cfg.dataset.city_model or "the city model", radius_m, len(d.footprints))
        return self._overlap

    def _events(self, lidar: RecordedLidar | None, imu: bool = True):
        return replay(self.gnss().events, lidar.events() if lidar is not None else None,
                      self.data.imu() if imu else None)

    def navigator(self, kind: str) -> Navigator:
        """The ``fgo`` (GNSS) or ``fusion`` navigator, run over the whole data set once."""
        if kind in self.navigators:
            return self.navigators[kind]
        g = self.gnss()
        d = self.data
        s = self.navigator_settings(kind)
        lidar = None
        if kind == "fusion" or (kind == "fgo" and self.perception_on()):
            lidar = RecordedLidar(self.recording(), d.T_body_lidar, self.cfg.fusion.odometry)
        name = {"fusion": "fusion_fixed_lag", "city": "fgo_city_fixed_lag"}.get(kind, "fgo_fixed_lag")
        self.navigators[kind] = self._run(Navigator(s, d.platform(g.systems), d.footprints, lidar, name))
        return self.navigators[kind]

    def _run(self, nav, wrap_decider=None):
        """``nav`` (a navigator or the UKF) over the whole data set, with its progress;
        ``wrap_decider``: what its NLOS decider is replaced with first (the oracle)."""
        if wrap_decider is not None:
            nav.decider = wrap_decider(nav.decider)
        self.progress(nav.name, 0.0)
        nav.run(self._events(nav.lidar), progress=lambda x: self.progress(nav.name, x),
                n_expected=len(self.gnss().events))
        return nav

    def ukf(self) -> UkfNavigator:
        g = self.gnss()
        d = self.data
        lidar = RecordedLidar(self.recording(), d.T_body_lidar, self.cfg.fusion.odometry)
        if d.imu() is None:
            log.warning("ukf: no IMU; constant-velocity prediction")
        self.navigators["ukf"] = self._run(UkfNavigator(self.ukf_settings(), self.navigator_settings("fusion"),
                                                        d.platform(g.systems), d.footprints, lidar, "ukf"))
        return self.navigators["ukf"]

    def ukf_settings(self):
        """The UKF's settings, with the IMU figures of ``ukf.imu_grade`` ('dataset': the grade the
        simulated data set's IMU was made with)."""
        s = self.cfg.ukf
        if not s.imu_grade:
            return s
        grade = s.imu_grade
        if grade == "dataset":
            grade = dataset_imu_grade(self.data.sim_dir)
        return s.with_imu_grade(grade)

    # -- snapshot with the navigator's decisions --------------------------------------------
    def wls_nc(self) -> Trajectory:
        if not self.perception_on():
            raise PgnssError("no LiDAR in this dataset (perception needs a bag)")
        return self.snapshot_with(self.navigator("fgo"), "wls_nc", self.cfg.perception.wls_nc_restore)

    def wls_city(self) -> Trajectory:
        return self.snapshot_with(self.navigator("city"), "wls_city", model_blocked_only=True)

    def snapshot_with(self, nav, name: str, restore: bool = True, model_blocked_only: bool = False) -> Trajectory:
        """The snapshot WLS with a navigator's per-epoch decisions (each made at that epoch's
        prediction); ``restore``: epochs the exclusions would lose get their strongest excluded
        signals back, down-weighted (``perception.wls_nc_restore``); ``model_blocked_only``: only
        the decisions on signals the city model blocks (the navigator's C/N0-only down-weighting
        is the graph's, not the snapshot's: where the model blocks nothing, ``wls_city`` is ``wls``)."""
        t0 = time.perf_counter()
        rc = self.gnss().rover
        excess = np.zeros(rc.pr_m.size)
        var = np.zeros(rc.pr_m.size)
        for r in nav.records:
            d = r.decisions
            if d is not None:
                m = d.model_blocked if model_blocked_only else np.ones(d.sat.size, bool)
                excess[d.rec_index[m]] = d.excess_m[m]
                var[d.rec_index[m]] = d.extra_var_m2[m]
        tj = self.snapshot_decided(name, excess, var, restore)
        tj.runtime_s = time.perf_counter() - t0 + float(np.sum(nav.front_end_s))
        return tj

    def snapshot_decided(self, name: str, excess_m: np.ndarray, extra_var_m2: np.ndarray,
                         restore: bool = True) -> Trajectory:
        """The snapshot WLS with per-record decisions: ``excess_m`` (n_records,) subtracted from
        the pseudoranges, ``extra_var_m2`` (n_records,) added to their variances (inf: excluded);
        ``restore``: epochs the exclusions would lose get their strongest excluded signals back,
        down-weighted (``perception.wls_nc_restore``)."""
        from ..perception.nlos import NlosConfig
        from ..perception.wls_nc import restore_for_geometry

        t0 = time.perf_counter()
        rc = self.gnss().rover
        var = np.asarray(extra_var_m2, float)
        scfg = self.spp_config("wls")
        wls = self.wls()
        if restore:
            var = restore_for_geometry(rc, var, wls.clock_systems, NlosConfig().downweight_sigma_m,
                                       wls.pos_ecef_m, scfg.max_gdop, scfg.elev_mask_deg)
        extra = np.where(np.isfinite(var), excess_m, np.nan)
        sol = solve_snapshot(rc, scfg, self.data.nav, x0_ecef_m=self.data.rover.header.approx_pos_ecef_m,
                             extra_m=extra, var_extra_m2=np.where(np.isfinite(var), var, 0.0), method=name)
        return snapshot_trajectory(sol, name, time.perf_counter() - t0)

    # -- the city methods with the decisions at the true position (evaluation only) ----------
    def city_oracle(self) -> dict[str, Trajectory]:
        """``<city method>_oracle``: each city method with its decisions taken at the true
        antenna position (no uncertainty), the same rules and floors; uses the truth, so it is
        evaluation only: how much of the possible gain the causal decisions reach."""
        from ..evaluation.oracle import TruthDecider

        d = self.data
        if d.truth is None:
            raise PgnssError("no truth in this dataset (the oracle decides at the true position)")
        nav = Navigator(self.navigator_settings("city"), d.platform(self.gnss().systems), d.footprints, None,
                        "fgo_city_fixed_lag_oracle")
        self._run(nav, lambda dec: TruthDecider(dec, d.truth, d.frame))
        want = set(self.cfg.methods)
        out = {}
        if Method.FGO_CITY_FIXED_LAG in want:
            out[nav.name] = nav.trajectory(smoothed=True)
        if Method.WLS_CITY in want:
            out["wls_city_oracle"] = self.snapshot_with(nav, "wls_city_oracle", model_blocked_only=True)
        if Method.FGO_CITY_BATCH in want:
            out["fgo_city_batch_oracle"] = OfflineBatch(nav, "fgo_city_batch_oracle").solve(d.footprints, passes=0)
        for t in out.values():
            t.info["oracle"] = True
        return out

    # -- offline ----------------------------------------------------------------------------
    def batch(self, kind: str) -> Trajectory:
        nav = self.navigator(kind)
        name = {"fusion": "fusion_batch", "city": "fgo_city_batch"}.get(kind, "fgo_batch")
        self.progress(name, 0.0)
        b = OfflineBatch(nav, name)
        if kind == "fusion":
            est = b.solve(nav.footprints, passes=self.cfg.fusion.batch_passes, redecide=True, rematch=True,
                          progress=lambda x: self.progress(name, x))
        elif kind == "city":
            # one solve on the navigator's causal decisions: re-deciding at the smoothed poses as
            # if they were exact was worse (hk-tst-20210517 M8T, inside coverage: 3.22 vs 3.01 m)
            est = b.solve(nav.footprints, passes=0, progress=lambda x: self.progress(name, x))
        else:
            est = b.solve(nav.footprints, passes=self.cfg.graph.batch_passes if nav.lidar is not None else 0,
                          redecide=True,
                          progress=lambda x: self.progress(name, x))
        self.navigators[name] = b
        return est

    def raw_batch(self) -> Trajectory:
        """The batch without any NLOS handling (``fgo_batch_raw``: what the corrections gain)."""
        g = self.gnss()
        d = self.data
        gs = self.cfg.graph.model_copy(update={"marginals": False})
        return solve_batch([e.epoch for e in g.events], gs, d.frame, d.lever_arm_m, g.systems, "fgo_batch_raw")


#: the code whose output the LiDAR cache holds (a changed feature extractor or plane fit must not
#: reuse what the old one computed)
LIDAR_SOURCES = ("lidar", "perception", "navigation/lidar.py", "navigation/events.py", "navigation/sources.py")


__all__ = ["Stages", "snapshot_trajectory"]
