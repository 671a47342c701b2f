"""``pgnss run``: the main job, as a small pipeline that reads like its data flow.

    dataset -> snapshot solutions (ls, wls, dgnss) -> GNSS epochs -> graph (batch, fixed-lag)
            -> errors against ground truth -> run folder (config, metrics, report, plots, tracks)

Every estimator is run on the same measurements; the fixed-lag smoother is the streaming object
a live system would use, fed epoch by epoch. A method that fails is reported, the others still
run, and the run is marked incomplete (exit code 1).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from . import __version__
from .config import DatasetKind, Method, RunConfig
from .errors import InputFileError, PgnssError, SolverError
from .estimators.batch import solve_batch
from .estimators.fixed_lag import run_fixed_lag
from .estimators.result import TrajectoryEstimate
from .estimators.settings import PseudorangeMode
from .evaluation.metrics import ErrorStats, MatchedErrors, error_stats, match
from .evaluation.trajectory_io import Trajectory, read_trajectory
from .frames import EnuFrame
from .gnss.dgnss import dgnss, record_corrections
from .gnss.epochs import build_epochs
from .gnss.observables import code_observables
from .gnss.rinex import read_navs, read_obs
from .gnss.spp import Method as SppMethod
from .gnss.spp import SnapshotSolution, SppConfig, solve_snapshot
from .gnss.pipeline import check_nav_coverage
from .io.solution_files import atomic_write, write_solution_csv

log = logging.getLogger("pgnss_graph.run")
Progress = Callable[[str, float], None]


@dataclass
class DatasetBundle:
    """Everything a run reads: observations, navigation, base, truth, frames, map."""

    name: str
    rover_path: Path
    rover: object
    nav: object
    base: object | None
    base_pos_ecef_m: np.ndarray | None
    truth: Trajectory | None
    truth_label: str
    systems: str
    lever_arm_m: np.ndarray
    frame: EnuFrame | None
    footprints_xy: list[np.ndarray] = field(default_factory=list)
    sim_dir: Path | None = None
    bag: Path | None = None
    R_body_lidar: np.ndarray | None = None
    t_body_lidar_m: np.ndarray | None = None
    footprints: list = field(default_factory=list)
    satellites_csv: Path | None = None
    R_body_imu: np.ndarray | None = None


@dataclass
class MethodResult:
    name: str
    t_s: np.ndarray
    ecef_m: np.ndarray
    available: np.ndarray
    runtime_s: float
    latency_s: np.ndarray | None = None
    quat_xyzw: np.ndarray | None = None
    n_sat: np.ndarray | None = None
    hdop: np.ndarray | None = None
    status_word: str = "fix"
    filter_result: "MethodResult | None" = None


@dataclass
class RunResult:
    out_dir: Path
    stats: dict[str, ErrorStats]
    errors: dict[str, str]
    metrics: dict

    @property
    def complete(self) -> bool:
        return not self.errors


def cache_dir() -> Path:
    return Path(os.environ.get("PGNSS_CACHE_DIR", Path.home() / ".cache" / "pgnss_graph"))


def simulated_dataset(scenario_path: Path, progress: Progress) -> Path:
    """The scenario's data set, simulated once and reused (keyed by the resolved scenario)."""
    from .sim.scenario import load_scenario, scenario_to_yaml
    from .sim.simulate import simulate

    sc = load_scenario(scenario_path)
    key = hashlib.sha256((scenario_to_yaml(sc) + __version__).encode()).hexdigest()[:12]
    d = cache_dir() / "sim" / f"{sc.name}-{key}"
    if (d / "summary.json").exists():
        log.info("reusing the simulated data set in %s", d)
        return d
    d.parent.mkdir(parents=True, exist_ok=True)
    simulate(sc, d, lambda stage, f: progress(f"simulate: {stage}", f))
    return d


def load_dataset(cfg: RunConfig, progress: Progress) -> DatasetBundle:
    ds = cfg.dataset
    if ds.kind == DatasetKind.SIMULATED:
        d = simulated_dataset(ds.scenario, progress)
        frames = yaml.safe_load((d / "frames.yaml").read_text())
        o = frames["enu_origin"]
        frame = EnuFrame.at_geodetic(np.deg2rad(o["lat_deg"]), np.deg2rad(o["lon_deg"]), o["height_m"])
        from .citymodel.footprints import read_geojson

        city = read_geojson(d / "city.geojson", frame)
        fps = [f.xy_m for f in city]
        return DatasetBundle(
            name=cfg.run_name, rover_path=d / "rover.obs", rover=read_obs(d / "rover.obs"),
            nav=read_navs([d / "nav.rnx"]), base=read_obs(d / "base.obs"),
            base_pos_ecef_m=np.array(frames["base_antenna_ecef_m"]),
            truth=read_trajectory(d / "truth.csv"), truth_label="simulator truth",
            systems="GC", lever_arm_m=np.array(frames["antenna_lever_arm_body_m"]), frame=frame,
            footprints_xy=fps, sim_dir=d, bag=d / "sensors",
            R_body_lidar=np.array(frames["T_body_lidar"]["rotation_matrix"]),
            t_body_lidar_m=np.array(frames["T_body_lidar"]["translation_m"]), footprints=city,
            satellites_csv=d / "satellites.csv",
            R_body_imu=_rotation_of(frames.get("T_body_imu")))
    rover = read_obs(ds.rover_obs)
    nav = read_navs(ds.nav)
    base = read_obs(ds.base_obs) if ds.base_obs else None
    bpos = (np.array(ds.base_pos_ecef_m) if ds.base_pos_ecef_m is not None
            else (base.header.approx_pos_ecef_m if base is not None else None))
    if base is not None and bpos is None:
        raise PgnssError(f"{ds.base_obs}: no APPROX POSITION XYZ; give dataset.base_pos_ecef_m")
    truth = read_trajectory(ds.truth) if ds.truth else None
    bundle = DatasetBundle(cfg.run_name, ds.rover_obs, rover, nav, base, bpos, truth, ds.truth_label,
                           ds.systems, np.array(ds.lever_arm_m), None)
    if ds.enu_origin is not None:
        lat, lon, h = ds.enu_origin
        bundle.frame = EnuFrame.at_geodetic(np.deg2rad(lat), np.deg2rad(lon), h)
    elif ds.city_model is not None:
        x0 = rover.header.approx_pos_ecef_m
        if x0 is None or not np.any(x0):
            raise PgnssError(f"{ds.rover_obs}: no APPROX POSITION XYZ to place the city model; "
                             "give dataset.enu_origin")
        bundle.frame = EnuFrame.at(np.asarray(x0, float))
    if ds.city_model is not None:
        bundle.footprints = read_city_model(ds.city_model, bundle.frame, ds.city_default_height_m)
        bundle.footprints_xy = [f.xy_m for f in bundle.footprints]
    if ds.lidar is not None:
        if not Path(ds.lidar).exists():
            raise InputFileError(Path(ds.lidar), "LiDAR source not found (dataset.lidar)")
        bundle.bag = Path(ds.lidar)
        ext = ds.T_body_lidar
        if ext is None:
            log.warning("dataset.T_body_lidar not given: the LiDAR is taken at the body origin, "
                        "axes aligned")
            from .config import Extrinsic

            ext = Extrinsic()
        bundle.R_body_lidar = ext.rotation_matrix()
        bundle.t_body_lidar_m = np.array(ext.translation_m, float)
    if ds.T_body_imu is not None:
        bundle.R_body_imu = ds.T_body_imu.rotation_matrix()
    return bundle


def _rotation_of(ext: dict | None) -> np.ndarray | None:
    """Rotation of a frames.yaml extrinsic (``rotation_matrix``, else roll/pitch/yaw in degrees)."""
    if not ext:
        return None
    if "rotation_matrix" in ext:
        return np.array(ext["rotation_matrix"], float)
    from .config import Extrinsic

    return Extrinsic(**{k: ext[k] for k in ("translation_m", "rotation_rpy_deg") if k in ext}).rotation_matrix()


def read_city_model(path: Path, frame: EnuFrame, default_height_m: float) -> list:
    """Footprints with heights from GeoJSON (``.geojson``/``.json``) or an OpenStreetMap extract
    (``.osm``, ``.osm.pbf``, ``.pbf``), chosen by the file name."""
    name = Path(path).name.lower()
    if name.endswith((".osm", ".pbf", ".osm.bz2")):
        from .citymodel.osm import read_osm_buildings

        b = read_osm_buildings(path, frame, default_height_m)
        log.info("%s: %d buildings (heights: %s); %d skipped", path, len(b.footprints),
                 ", ".join(f"{k} {v}" for k, v in sorted(b.height_sources.items())), len(b.skipped))
        return b.footprints
    from .citymodel.footprints import read_geojson

    return read_geojson(path, frame)


class RunPipeline:
    """Run every configured method on one dataset and write the run folder."""

    def __init__(self, cfg: RunConfig, out_dir: str | Path, progress: Progress | None = None) -> None:
        self.cfg = cfg
        self.out = Path(out_dir)
        self.progress = progress or (lambda stage, f: None)

    def run(self) -> RunResult:
        cfg = self.cfg
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "config.yaml").write_text(yaml.safe_dump(cfg.resolved(), sort_keys=False))
        errors: dict[str, str] = {}
        results: dict[str, MethodResult] = {}
        self.progress("reading data", 0.0)
        data = load_dataset(cfg, self.progress)
        rc = code_observables(data.rover, data.nav, data.systems)
        self._rc = rc
        self.observables = rc  # the rover's code observables (records that every per-signal array indexes)
        check_nav_coverage(data.rover, data.nav, rc)
        bc = code_observables(data.base, data.nav, data.systems) if data.base is not None else None
        spp_cfg = dict(elev_mask_deg=cfg.snapshot.elev_mask_deg, cn0_mask_dbhz=cfg.snapshot.cn0_mask_dbhz,
                       sigma0_m=cfg.snapshot.sigma0_m)
        x0 = data.rover.header.approx_pos_ecef_m
        wls_sol: SnapshotSolution | None = None
        for m in (Method.LS, Method.WLS, Method.DGNSS):
            if m not in cfg.methods and not (m == Method.WLS and _needs_wls(cfg)):
                continue
            if m == Method.DGNSS and bc is None:
                errors[m.value] = "no base station in this dataset"
                continue
            self.progress(f"snapshot {m.value}", 0.0)
            t0 = time.perf_counter()
            scfg = SppConfig.for_method(SppMethod(m.value), **spp_cfg)
            if m == Method.DGNSS:
                sol = dgnss(rc, bc, data.base_pos_ecef_m, scfg, data.nav, x0_ecef_m=x0)
            else:
                sol = solve_snapshot(rc, scfg, data.nav, x0_ecef_m=x0, method=m.value)
            if m == Method.WLS:
                wls_sol = sol
            if m in cfg.methods:
                results[m.value] = MethodResult(m.value, sol.week * 604800.0 + sol.tow_s, sol.pos_ecef_m,
                                                sol.available, time.perf_counter() - t0,
                                                n_sat=sol.n_sat, hdop=sol.hdop,
                                                status_word="dgnss" if m == Method.DGNSS else "fix")
        frame = data.frame
        if frame is None and wls_sol is not None and np.any(wls_sol.available):
            frame = EnuFrame.at(wls_sol.pos_ecef_m[np.nonzero(wls_sol.available)[0][0]])
        graph_methods = [m for m in (Method.FGO_BATCH, Method.FGO_FIXED_LAG) if m in cfg.methods]
        self.perception = None
        # the fusion methods and the UKF use the perception's corrections too
        wants_fusion = any(m in cfg.methods for m in (Method.FUSION_BATCH, Method.FUSION_FIXED_LAG, Method.UKF))
        if graph_methods or Method.WLS_NC in cfg.methods or wants_fusion:
            if wls_sol is None or not np.any(wls_sol.available):
                for m in graph_methods + ([Method.WLS_NC] if Method.WLS_NC in cfg.methods else []):
                    errors[m.value] = "no epoch has a snapshot fix to start from"
                graph_methods = []
            else:
                epochs = self._epochs(rc, bc, wls_sol, data)
                if self._perception_on(data):
                    try:
                        epochs = self._perceive(rc, epochs, wls_sol, data, frame, results, spp_cfg, x0)
                    except (SolverError, PgnssError) as exc:
                        errors["perception"] = str(exc)
                        log.error("perception: %s", exc)
                elif Method.WLS_NC in cfg.methods:
                    errors[Method.WLS_NC.value] = "no LiDAR in this dataset (perception needs a bag)"
                for m in graph_methods:
                    try:
                        results[m.value] = self._graph(m, epochs, wls_sol, data, frame)
                        filt = results[m.value].filter_result
                        if filt is not None:
                            results[filt.name] = filt
                    except SolverError as exc:
                        errors[m.value] = str(exc)
                        log.error("%s: %s", m.value, exc)
        self.fusion = None
        fusion_methods = [m for m in (Method.FUSION_BATCH, Method.FUSION_FIXED_LAG, Method.UKF) if m in cfg.methods]
        if fusion_methods:
            why = self._fusion_unavailable(data, wls_sol)
            if why:
                for m in fusion_methods:
                    errors[m.value] = why
            else:
                try:
                    self._fusion(rc, bc, wls_sol, data, frame, fusion_methods, results, errors)
                except (SolverError, PgnssError) as exc:
                    for m in fusion_methods:
                        errors.setdefault(m.value, str(exc))
                    log.error("fusion: %s", exc)
        # kept for library callers (calibration, notebooks)
        self.data, self.results, self.frame = data, results, frame
        return self._write(data, results, errors, frame)

    def _fusion_unavailable(self, data: DatasetBundle, wls_sol) -> str:
        f = self.cfg.fusion
        if data.bag is None or not Path(data.bag).exists():
            why = "no LiDAR in this dataset (fusion needs a bag, KITTI folder or PCD files)"
        elif not data.footprints:
            why = "no city model in this dataset (fusion needs dataset.city_model)"
        elif wls_sol is None or not np.any(wls_sol.available):
            why = "no epoch has a snapshot fix to start from"
        else:
            return ""
        if f.enabled:
            raise PgnssError(f"fusion.enabled is true but {why}")
        return why

    def _fusion(self, rc, bc, wls_sol, data: DatasetBundle, frame: EnuFrame, methods, results, errors) -> None:
        from .fusion.estimators import NlosGate, run_fusion_fixed_lag, solve_fusion_batch
        from .fusion.frontend import LidarFrontEnd

        f = self.cfg.fusion
        mode = f.pseudorange_mode or (PseudorangeMode.DOUBLE_DIFFERENCE if bc is not None
                                      else PseudorangeMode.UNDIFFERENCED)
        g = self.cfg.graph.model_copy(update={"pseudorange_mode": mode})
        base_epochs = self._epochs(rc, bc, wls_sol, data, g)
        t_ep = np.array([e.t_s for e in base_epochs])
        fp, scans, feats = self._odometry(data, t_ep)
        fe = LidarFrontEnd(fp, t_ep, data.R_body_lidar, data.t_body_lidar_m, data.footprints,
                           f.odometry, f.matching, f.features, f.covariance,
                           (f.prior_robust.kernel, f.prior_robust.k), f.use_city_model_priors, scans, feats)
        perc = self.perception
        ex = perc.excess_m if perc is not None else None
        var = perc.extra_var_m2 if perc is not None else None
        systems = wls_sol.clock_systems
        self.fusion = {"frontend": fe, "priors": {}, "mode": mode.value, "odometry": fp}
        imu = self._imu_stream(data) if f.imu else None
        forward = None
        # the online pass first: the batch starts its matching from it
        order = {Method.FUSION_FIXED_LAG: 0, Method.FUSION_BATCH: 1, Method.UKF: 2}
        for m in sorted(methods, key=lambda m: order[m]):
            gate = NlosGate(base_epochs, ex, var, fe, frame, f.city_model_nlos.value)
            self.progress(m.value, 0.0)
            try:
                if m == Method.UKF:
                    est = self._ukf(gate, fe, data, frame, systems)
                    results[m.value] = _graph_result(m.value, est, mode, base_epochs)
                    continue
                if m == Method.FUSION_BATCH:
                    est, priors = solve_fusion_batch(gate, fe, g, frame, data.lever_arm_m, systems,
                                                     f.batch_passes, progress=lambda x: self.progress(m.value, x),
                                                     initial=forward, imu=imu, imu_noise=f.imu_noise)
                    self.fusion["gate"] = gate
                else:
                    est, priors = run_fusion_fixed_lag(gate, fe, g, frame, data.lever_arm_m, systems,
                                                       progress=lambda x: self.progress(m.value, x),
                                                       imu=imu, imu_noise=f.imu_noise)
                    forward = est
                    self.fusion.setdefault("gate", gate)
            except SolverError as exc:
                errors[m.value] = str(exc)
                log.error("%s: %s", m.value, exc)
                continue
            self.fusion["priors"][m.value] = priors
            results[m.value] = _graph_result(m.value, est, mode, base_epochs)
            filt = results[m.value].filter_result
            if filt is not None:
                results[filt.name] = filt

    def _imu_series(self, data: DatasetBundle):
        """The bag's IMU (read once per run: perception, the UKF and the graph share it), or None."""
        if not hasattr(self, "_imu"):
            from .perception.run import read_imu_or_none

            topic = self.cfg.perception.imu_topic
            self._imu = (read_imu_or_none(data.bag, topic) if topic and data.bag is not None
                         and not _is_file_folder(Path(data.bag)) else None)
        return self._imu

    def _imu_stream(self, data: DatasetBundle):
        """The bag's IMU in the body frame (GPS seconds) for the graph's preintegration."""
        from .datasets.ros_messages import unix_ns_to_gps
        from .factors.imu import ImuStream

        series = self._imu_series(data)
        if series is None:
            raise PgnssError("fusion.imu is true but the LiDAR source has no IMU (a bag with "
                             "perception.imu_topic is needed)")
        R = data.R_body_imu if data.R_body_imu is not None else np.eye(3)
        return ImuStream.from_series(series, R, unix_ns_to_gps)

    def _ukf(self, gate, fe, data: DatasetBundle, frame: EnuFrame, systems):
        """The reference UKF on the stream ``fusion_*`` sees, predicted with the IMU of the bag
        (constant velocity when the LiDAR source has no IMU)."""
        from .estimators.ukf import run_ukf

        imu = self._imu_series(data)
        if imu is None:
            log.warning("ukf: no IMU; constant-velocity prediction")
        fe.matches = {}  # the UKF's own matches (the dict is shared by the methods)
        R_bi = data.R_body_imu if data.R_body_imu is not None else np.eye(3)
        est = run_ukf(gate, fe, imu, self.cfg.ukf, frame, data.lever_arm_m, systems, R_body_imu=R_bi,
                      progress=lambda x: self.progress("ukf", x))
        self.fusion["priors"]["ukf"] = dict(fe.matches)
        return est

    def _odometry(self, data: DatasetBundle, t_ep: np.ndarray):
        """KISS-ICP over the dataset's LiDAR, cached next to the simulated data (or in the cache
        folder) by a key of the frames, the settings and the epochs."""
        from .datasets.lidar_files import iter_frames
        from .fusion.frontend import load_scans, prepare_scans, save_scans
        from .lidar.odometry import run_kiss_icp

        f = self.cfg.fusion
        src = Path(data.bag)
        files = sorted(src.rglob("*")) if src.is_dir() else [src]
        stamp = "|".join(f"{q.name}:{q.stat().st_size}:{int(q.stat().st_mtime)}" for q in files if q.is_file())
        key = hashlib.sha256((stamp + f.odometry.model_dump_json() + f.features.model_dump_json()
                              + f.lidar_topic + str(self.cfg.dataset.lidar_rate_hz)
                              + hashlib.sha256(np.round(t_ep, 3).tobytes()).hexdigest()
                              + __version__ + _source_digest()).encode()).hexdigest()[:16]
        path = cache_dir() / "odometry" / f"{key}.npz"
        if path.exists():
            try:
                log.info("reusing the LiDAR odometry in %s", path)
                return load_scans(path)
            except Exception as exc:  # a damaged cache is recomputed, never trusted
                log.warning("odometry cache %s unreadable (%s); recomputing", path, exc)
        n_expected = int((t_ep[-1] - t_ep[0] + 1.0) * self.cfg.dataset.lidar_rate_hz) if len(t_ep) else None
        self.progress("lidar odometry", 0.0)
        fp = run_kiss_icp(iter_frames(src, f.lidar_topic, self.cfg.dataset.lidar_rate_hz), f.odometry,
                          keep_near_s=t_ep, progress=lambda x: self.progress("lidar odometry", x),
                          n_expected=n_expected)
        if len(fp) < 2:
            raise PgnssError(f"{src}: LiDAR odometry registered {len(fp)} frames; "
                             + (fp.skipped[0] if fp.skipped else "no frames"))
        scans, feats = prepare_scans(fp, f.features)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_scans(path, fp, scans, feats)
        return fp, scans, feats

    def _perception_on(self, data: DatasetBundle) -> bool:
        p = self.cfg.perception
        has_bag = data.bag is not None and data.bag.exists()
        if p.enabled and not has_bag:
            raise PgnssError("perception.enabled is true but the dataset has no LiDAR bag")
        return has_bag if p.enabled is None else bool(p.enabled)

    def _perceive(self, rc, epochs, wls_sol, data: DatasetBundle, frame: EnuFrame, results, spp_cfg, x0):
        """First pass (uncorrected graph) -> poses -> LiDAR NLOS decisions -> wls_nc and corrected
        epochs for the graph methods."""
        from .gnss.epochs import apply_corrections
        from .perception.nlos import NlosConfig, NoReflector
        from .perception.run import perceive
        from scipy.spatial.transform import Rotation

        p = self.cfg.perception
        g = self.cfg.graph
        self.progress("perception: first pass", 0.0)
        raw = solve_batch(epochs, g.model_copy(update={"marginals": False}), frame, data.lever_arm_m,
                          wls_sol.clock_systems, method="fgo_batch_raw")
        results["fgo_batch_raw"] = _graph_result("fgo_batch_raw", raw, g.pseudorange_mode, epochs)
        R = Rotation.from_quat(raw.quat_xyzw).as_matrix()
        nl = NlosConfig(margin_deg=p.margin_deg, no_reflector=NoReflector(p.no_reflector),
                        correction_sigma_m=p.correction_sigma_m)
        perc = perceive(data.bag, rc, raw.t_s, R, raw.pos_enu_m, frame, data.lever_arm_m,
                        data.R_body_lidar, data.t_body_lidar_m,
                        data.footprints if p.use_city_model else [], p.default_height_m, nl,
                        p.cn0_deficit_db, g.elev_mask_deg, p.lidar_topic, p.imu_topic,
                        progress=lambda f: self.progress("perception", f),
                        city_model_nlos=p.city_model_nlos and p.use_city_model,
                        imu=self._imu_series(data) if p.imu_topic else None)
        self.perception = perc
        if Method.WLS_NC in self.cfg.methods:
            t0 = time.perf_counter()
            scfg = SppConfig.for_method(SppMethod.WLS, **spp_cfg)
            var = perc.extra_var_m2
            if p.wls_nc_restore:
                var = _restore_for_geometry(rc, var, wls_sol.clock_systems, NlosConfig().downweight_sigma_m,
                                            wls_sol.pos_ecef_m, scfg.max_gdop, scfg.elev_mask_deg)
            extra = np.where(np.isfinite(var), perc.excess_m, np.nan)
            sol = solve_snapshot(rc, scfg, data.nav, x0_ecef_m=x0, extra_m=extra,
                                 var_extra_m2=np.where(np.isfinite(var), var, 0.0), method="wls_nc")
            results["wls_nc"] = MethodResult("wls_nc", sol.week * 604800.0 + sol.tow_s, sol.pos_ecef_m,
                                             sol.available, time.perf_counter() - t0, n_sat=sol.n_sat,
                                             hdop=sol.hdop)
        return apply_corrections(epochs, perc.excess_m, perc.extra_var_m2)

    def _epochs(self, rc, bc, wls_sol, data, g=None):
        g = g or self.cfg.graph
        corr = var = None
        if g.pseudorange_mode == PseudorangeMode.DOUBLE_DIFFERENCE:
            if bc is None:
                raise PgnssError("graph.pseudorange_mode double_difference needs a base station")
            corr, var, _ = record_corrections(rc, bc, data.base_pos_ecef_m,
                                              SppConfig(elev_mask_deg=g.elev_mask_deg, iono=False))
        return build_epochs(rc, wls_sol, data.nav, g.elev_mask_deg, g.cn0_mask_dbhz,
                            g.pseudorange_sigma0_m, g.doppler_sigma_m_s, corr, var)

    def _graph(self, m: Method, epochs, wls_sol: SnapshotSolution, data: DatasetBundle,
               frame: EnuFrame) -> MethodResult:
        systems = wls_sol.clock_systems
        g = self.cfg.graph
        self.progress(m.value, 0.0)
        if m == Method.FGO_BATCH:
            est = solve_batch(epochs, g, frame, data.lever_arm_m, systems)
        else:
            est = run_fixed_lag(epochs, g, frame, data.lever_arm_m, systems,
                                progress=lambda f: self.progress(m.value, f))
        return _graph_result(m.value, est, g.pseudorange_mode, epochs)

    def _write(self, data: DatasetBundle, results: dict[str, MethodResult], errors: dict[str, str],
               frame: EnuFrame | None) -> RunResult:
        out = self.out
        (out / "trajectories").mkdir(exist_ok=True)
        stats: dict[str, ErrorStats] = {}
        matched: dict[str, MatchedErrors] = {}
        methods_json = {}
        for name, r in results.items():
            week = np.floor(r.t_s / 604800.0).astype(int)
            tow = r.t_s - week * 604800.0
            status = np.where(r.available, r.status_word, "unavailable")
            write_solution_csv(out / "trajectories" / f"{name}.csv", week, tow, status, r.ecef_m,
                               r.n_sat if r.n_sat is not None else np.zeros(r.t_s.size, int),
                               r.hdop if r.hdop is not None else np.full(r.t_s.size, np.nan))
            if frame is not None:
                _write_tum(out / "trajectories" / f"{name}.tum", r, frame)
            entry = {"runtime_s": round(r.runtime_s, 4),
                     "epoch_latency_p95_ms": (round(float(np.nanpercentile(r.latency_s, 95)) * 1e3, 3)
                                              if r.latency_s is not None and np.isfinite(r.latency_s).any()
                                              else None)}
            if data.truth is not None:
                mm = match(Trajectory(r.t_s, r.ecef_m, r.available), data.truth)
                st = error_stats(mm)
                stats[name], matched[name] = st, mm
                entry.update({k: _round(getattr(st, k)) for k in (
                    "h_mean_m", "h_std_m", "h_rms_m", "h_p50_m", "h_p95_m", "h_max_m", "v_rms_m",
                    "availability")})
                entry["n_epochs"] = st.n_epochs
            else:
                entry["availability"] = round(float(np.mean(r.available)), 4)
                entry["n_epochs"] = int(r.t_s.size)
            methods_json[name] = entry
        nlos_block, table2 = self._nlos_outputs(data, results, matched)
        metrics = {"dataset": data.name, "truth": data.truth_label if data.truth is not None else None,
                   "complete": not errors, "errors": errors, "methods": methods_json, "nlos": nlos_block,
                   "pgnss_graph": __version__}
        if table2:
            metrics["nlos_epochs"] = table2
        fusion_block, fusion_plots = self._fusion_outputs(data, results, frame)
        if fusion_block:
            metrics["fusion"] = fusion_block
        with atomic_write(out / "metrics.json") as f:
            json.dump(metrics, f, indent=2)
        plots = []
        if self.cfg.plots and matched:
            plots = self._plots(data, results, matched, frame)
        from .evaluation.report import write_report

        if self.perception is not None and self.cfg.plots:
            plots += self._skyplots(data)
        plots += fusion_plots
        write_report(out / "report.md", data.name, metrics, stats, plots, data.truth_label)
        return RunResult(out, stats, errors, metrics)

    def _nlos_outputs(self, data, results, matched) -> tuple[dict | None, dict]:
        """NLOS scores against the simulator's labels, and the errors on corrected epochs only
        (the second table of Wen et al.)."""
        perc = self.perception
        if perc is None:
            return None, {}
        from .evaluation.nlos_metrics import nlos_scores, truth_labels

        block = {"frames_used": perc.frames_used, "seconds_per_frame": round(perc.seconds_per_frame, 4),
                 "n_corrected": int(np.sum(perc.action == "corrected")),
                 "n_excluded": int(np.sum(perc.action == "excluded"))}
        if data.satellites_csv is not None and data.satellites_csv.exists():
            self._truth_nlos = truth_labels(data.satellites_csv, self._rc)
            block.update(nlos_scores(perc.nlos, self._truth_nlos, perc.evaluated))
        table2 = {}
        rc = self._rc
        corrected_t = gps_seconds_of(rc)[perc.corrected_epochs(rc)]
        for name, mm in matched.items():
            sel = np.isin(np.round(mm.t_gps_s), np.round(corrected_t))
            if np.any(sel):
                st = error_stats(MatchedErrors(mm.t_gps_s[sel], mm.err_enu_m[sel], mm.available[sel]))
                table2[name] = {k: _round(getattr(st, k)) for k in ("h_mean_m", "h_std_m", "h_rms_m",
                                                                     "availability")}
                table2[name]["n_epochs"] = st.n_epochs
        return block, table2

    def _fusion_outputs(self, data, results, frame) -> tuple[dict | None, list[Path]]:
        """The LiDAR front end's own figures: odometry, city-model matches (errors and NEES
        against the truth), ray-cast NLOS against the simulator's labels, next to the LiDAR's."""
        fu = self.fusion
        if not fu:
            return None, []
        from .evaluation.fusion_metrics import match_errors, match_summary, odometry_errors, truth_body_enu
        from scipy.spatial.transform import Rotation

        fe, fp = fu["frontend"], fu["odometry"]
        block: dict = {"pseudorange_mode": fu["mode"], "city_model_nlos": self.cfg.fusion.city_model_nlos.value,
                       "odometry": {"frames_registered": len(fp), "frames_skipped": len(fp.skipped),
                                    "seconds_per_frame": round(float(fp.seconds_per_frame), 4),
                                    "relative_poses": len(fe.rel), "epochs": int(fe.t_ep.size)},
                       "matching": {}}
        if fe.match_seconds:
            block["matching"]["seconds_per_match"] = round(float(np.mean(fe.match_seconds)), 4)
        ref_name = next((n for n in ("fusion_batch", "fusion_fixed_lag") if n in results), None)
        plots: list[Path] = []
        errs = {}
        if ref_name is not None:
            r = results[ref_name]
            if r.quat_xyzw is not None and r.t_s.size == fe.t_ep.size:
                R = Rotation.from_quat(r.quat_xyzw).as_matrix()
                body = frame.to_enu(r.ecef_m) - np.einsum("nij,j->ni", R, data.lever_arm_m)
                truth_body = (truth_body_enu(data.truth, r.t_s, frame, R, data.lever_arm_m)
                              if data.truth is not None else None)
                if truth_body is not None:
                    block["odometry"].update(odometry_errors(list(fe.rel.values()), truth_body, R))
                for name, pri in fu["priors"].items():
                    ent = {"n_attempted": len(pri), "n_accepted": int(sum(pm.ok for pm in pri.values())),
                           "rejected": _reasons(pri)}
                    if truth_body is not None:
                        me = match_errors(pri, r.t_s, truth_body)
                        errs[name] = me
                        ent.update(match_summary(me))
                    block["matching"][name] = ent
                self.match_errors = errs  # per method, for calibration and notebooks
                if self.cfg.plots:
                    plots += self._fusion_plots(data, fu, body, ref_name, frame, errs)
        gate = fu.get("gate")
        if gate is not None and data.satellites_csv is not None and data.satellites_csv.exists():
            from .evaluation.nlos_metrics import nlos_scores, truth_labels

            tn = getattr(self, "_truth_nlos", None)
            if tn is None:
                tn = truth_labels(data.satellites_csv, self._rc)
            ev = gate.evaluated_rec[: tn.size]
            cm = {"city_model": nlos_scores(gate.blocked_rec[: tn.size], tn, ev)}
            if self.perception is not None:
                both = ev & self.perception.evaluated
                cm["perception_same_signals"] = nlos_scores(self.perception.nlos, tn, both)
            block["nlos_by_ray_casting"] = cm
        return block, plots

    def _fusion_plots(self, data, fu, body_enu, ref_name, frame, errs) -> list[Path]:
        from .evaluation.plots import nees_over_time, priors_over_map

        pdir = self.out / "plots"
        pdir.mkdir(exist_ok=True)
        out = []
        pri = fu["priors"].get(ref_name) or next(iter(fu["priors"].values()), {})
        acc = [pm for pm in pri.values() if pm.ok]
        if acc:
            truth_enu = (frame.to_enu(data.truth.pos_ecef_m[data.truth.available])
                         if data.truth is not None and not data.truth.static else None)
            out.append(priors_over_map(np.array([pm.p_body_enu_m for pm in acc]),
                                       np.array([pm.cov_enu_m2 for pm in acc]), pdir / "city_model_priors.png",
                                       data.footprints_xy, body_enu, truth_enu, ref_name,
                                       f"{data.name}: city-model priors ({ref_name})",
                                       every=self.cfg.fusion.plots_every))
        me = errs.get(ref_name)
        if me is not None and np.any(me.usable):
            u = me.usable
            out.append(nees_over_time(me.t_s[u], me.nees[u], pdir / "city_model_nees.png",
                                      title=f"{data.name}: city-model match NEES ({ref_name})"))
        return out

    def _skyplots(self, data) -> list[Path]:
        from .evaluation.plots import skyplot

        perc = self.perception
        views = perc.views
        if not views:
            return []
        pdir = self.out / "plots"
        pdir.mkdir(exist_ok=True)
        # The epochs with the most NLOS decisions, spread over the run.
        order = sorted(views, key=lambda e: -int(np.sum(views[e].action != "los")))
        chosen = sorted(order[: self.cfg.perception.skyplots])
        out = []
        truth = getattr(self, "_truth_nlos", None)
        for e in chosen:
            v = views[e]
            tn = None
            if truth is not None:
                m = (self._rc.epoch == e) & self._rc.usable
                tn = truth[m]
            out.append(skyplot(v, pdir / f"skyplot_epoch{e:04d}.png",
                               f"{data.name}: epoch {e}, top edges and decisions", tn))
        return out

    def _plots(self, data, results, matched, frame) -> list[Path]:
        from .evaluation.plots import error_cdf, error_over_time, trajectories_over_map

        pdir = self.out / "plots"
        pdir.mkdir(exist_ok=True)
        paths = [error_over_time(matched, pdir / "error_over_time.png", f"{data.name}: horizontal error"),
                 error_cdf(matched, pdir / "error_cdf.png", f"{data.name}: error CDF")]
        duel = {n: matched[n] for n in ("ukf", "fusion_fixed_lag", "fusion_batch") if n in matched}
        if "ukf" in duel and len(duel) > 1:
            # the filter the graph must beat, on the same measurements
            paths += [error_over_time(duel, pdir / "ukf_vs_graph_error.png", f"{data.name}: UKF vs factor graph"),
                      error_cdf(duel, pdir / "ukf_vs_graph_cdf.png", f"{data.name}: UKF vs factor graph")]
        if frame is not None:
            tracks = {n: frame.to_enu(r.ecef_m[r.available]) for n, r in results.items()}
            truth_enu = frame.to_enu(data.truth.pos_ecef_m[data.truth.available]) if data.truth is not None else None
            paths.append(trajectories_over_map(tracks, pdir / "trajectories.png", data.footprints_xy,
                                               truth_enu, f"{data.name}: trajectories"))
        return paths


def gps_seconds_of(co) -> np.ndarray:
    from .gnss.time import gps_seconds

    return gps_seconds(co.epoch_week, co.epoch_tow_s)


def _needs_wls(cfg: RunConfig) -> bool:
    return any(m in cfg.methods for m in (Method.FGO_BATCH, Method.FGO_FIXED_LAG, Method.WLS_NC,
                                          Method.FUSION_BATCH, Method.FUSION_FIXED_LAG, Method.UKF))


def _restore_for_geometry(rc, extra_var_m2: np.ndarray, systems, sigma_m: float,
                          pos_ecef_m: np.ndarray | None = None, max_gdop: float = 30.0,
                          elev_mask_deg: float = 0.0) -> np.ndarray:
    """Per-record extra variance (m^2, inf = excluded) with the fewest excluded signals restored.

    Pure exclusion leaves some canyon epochs with fewer satellites than unknowns (3 + one clock per
    constellation), or with a geometry whose GDOP fails the snapshot's gate, and loses them. In
    such an epoch the excluded signals with the highest C/N0 (the least attenuated, so the
    likeliest to be LOS or short-delay) come back, down-weighted to ``sigma_m``, one at a time,
    until the epoch has one more signal than unknowns and (when ``pos_ecef_m`` (n_epochs, 3), the
    receiver positions to compute the geometry at, is given) a GDOP within ``max_gdop``.
    """
    from .frames import azimuth_elevation

    var = extra_var_m2.copy()
    el = np.full(rc.epoch.size, np.pi / 2)
    if pos_ecef_m is not None:
        for e in range(rc.n_epochs):
            m = rc.epoch == e
            if np.isfinite(pos_ecef_m[e]).all():
                _, el[m] = azimuth_elevation(pos_ecef_m[e], np.where(np.isfinite(rc.sat_pos_ecef_m[m]),
                                                                       rc.sat_pos_ecef_m[m], 1e7))
    above = rc.usable & (el >= np.deg2rad(elev_mask_deg))

    def gdop(idx: np.ndarray, e: int) -> float:
        if pos_ecef_m is None or not np.isfinite(pos_ecef_m[e]).all():
            return 0.0
        u = rc.sat_pos_ecef_m[idx] - pos_ecef_m[e]
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        sy = sorted(set(rc.system[idx]))
        G = np.column_stack([-u] + [(rc.system[idx] == q).astype(float) for q in sy])
        try:
            return float(np.sqrt(np.trace(np.linalg.inv(G.T @ G))))
        except np.linalg.LinAlgError:
            return np.inf

    for e in range(rc.n_epochs):
        m = np.nonzero((rc.epoch == e) & above)[0]
        cand = m[~np.isfinite(var[m])]
        if cand.size == 0:
            continue
        cand = cand[np.argsort(-np.where(np.isfinite(rc.cn0_dbhz[cand]), rc.cn0_dbhz[cand], -np.inf), kind="stable")]
        for c in [None] + list(cand):
            if c is not None:
                var[c] = sigma_m ** 2
            kept = m[np.isfinite(var[m])]
            need = 3 + len(set(rc.system[kept]) & set(systems))
            if kept.size >= need + 1 and gdop(kept, e) <= max_gdop:
                break
    return var


def _graph_result(name: str, est: TrajectoryEstimate, mode: PseudorangeMode, epochs) -> MethodResult:
    t = est.t_s.copy()
    if mode == PseudorangeMode.UNDIFFERENCED and est.clocks_s:
        # The state's time is the receiver's: true time = nominal tag - receiver clock.
        t = t - next(iter(est.clocks_s.values()))
    n_sat = np.array([e.n for e in epochs])[: t.size]
    filt = est.info.get("filter")
    return MethodResult(name, t, est.antenna_ecef_m, est.available, est.runtime_s, est.latency_s,
                        est.quat_xyzw, n_sat=n_sat,
                        filter_result=None if filt is None else _graph_result(filt.method, filt, mode, epochs))


def _write_tum(path: Path, r: MethodResult, frame: EnuFrame) -> None:
    enu = frame.to_enu(r.ecef_m)
    q = r.quat_xyzw if r.quat_xyzw is not None else np.tile([0.0, 0.0, 0.0, 1.0], (r.t_s.size, 1))
    with atomic_write(path) as f:
        o = frame.origin_ecef_m
        f.write(f"# t_gps_s x y z qx qy qz qw: antenna position in ENU of ECEF origin "
                f"{o[0]:.3f} {o[1]:.3f} {o[2]:.3f}\n")
        for i in np.nonzero(r.available)[0]:
            qq = q[i] if np.isfinite(q[i]).all() else (0.0, 0.0, 0.0, 1.0)
            f.write(f"{r.t_s[i]:.4f} {enu[i, 0]:.4f} {enu[i, 1]:.4f} {enu[i, 2]:.4f} "
                    f"{qq[0]:.8f} {qq[1]:.8f} {qq[2]:.8f} {qq[3]:.8f}\n")


def _is_file_folder(p: Path) -> bool:
    """A folder of KITTI .bin or PCD scans (no IMU in it), not a bag."""
    return p.is_dir() and (any(p.glob("*.bin")) or any(p.glob("*.pcd")))


def _source_digest() -> str:
    """Digest of the code whose output the odometry cache holds (a changed feature extractor
    must not reuse features computed by the old one)."""
    from .lidar import features, odometry
    from .fusion import frontend

    h = hashlib.sha256()
    for mod in (features, odometry, frontend):
        h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()[:16]


def _reasons(priors: dict) -> dict[str, int]:
    """Counts of rejected matches by the first words of their reason."""
    out: dict[str, int] = {}
    for pm in priors.values():
        if not pm.ok:
            # the reason up to its first number: 'fitness 0.21 < 0.35' -> 'fitness'
            words = []
            for w in pm.reason.split():
                if any(c.isdigit() for c in w):
                    break
                words.append(w.strip("(,"))
            key = " ".join(words) or pm.reason.split(" ")[0] or "rejected"
            out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items(), key=lambda x: -x[1]))


def _round(v: float) -> float | None:
    return None if v is None or not np.isfinite(v) else round(float(v), 4)
