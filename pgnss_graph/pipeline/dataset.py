"""Loading a data set: the built-in simulator's (simulated once, cached) or RINEX files with
optional base, ground truth, LiDAR, IMU and city model.

:class:`Dataset` is what a run reads: the raw files parsed once, the platform (frame, lever arm,
extrinsics), the city model in ENU, and accessors for the derived streams (GNSS events, LiDAR
events, the IMU stream) that every estimator shares.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from .. import __version__
from ..config import DatasetKind, Extrinsic, RunConfig
from ..errors import InputFileError, PgnssError
from ..frames import EnuFrame
from ..gnss.rinex import read_navs, read_obs
from ..platform import Platform, pose_matrix
from ..trajectory import Trajectory

log = logging.getLogger("pgnss_graph.run")
Progress = Callable[[str, float], None]


def cache_dir() -> Path:
    """Where simulated data sets and LiDAR passes are cached (``$PGNSS_CACHE_DIR``)."""
    return Path(os.environ.get("PGNSS_CACHE_DIR", Path.home() / ".cache" / "pgnss_graph"))


#: the package's parts whose code shapes a simulated data set (the simulator and what it imports
#: from the package; not the estimators, which read it)
SIMULATOR_SOURCES = ("sim", "citymodel", "gnss", "sensors", "datasets", "frames.py", "io/solution_files.py")


def code_digest(parts: tuple[str, ...]) -> str:
    """Digest of the package's source files under ``parts`` (paths relative to the package: a
    folder's ``.py`` files, recursively, or one file). A cache keyed by it is not reused after
    the code that wrote it changed, although the version number did not."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for part in parts:
        q = root / part
        for f in sorted(q.rglob("*.py")) if q.is_dir() else [q]:
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def simulation_key(scenario_yaml: str) -> str:
    """Cache key of a simulated data set: the resolved scenario, the version and the simulator's code."""
    return hashlib.sha256((scenario_yaml + __version__ + code_digest(SIMULATOR_SOURCES)).encode()).hexdigest()[:12]


@dataclass
class Dataset:
    """Everything a run reads.

    Attributes
    ----------
    name : run name;  rover_path : rover RINEX file
    rover, nav, base : parsed RINEX (``base`` None without a base station)
    base_pos_ecef_m : (3,) base antenna, or None
    truth : ground truth, or None;  truth_label : how the report names it
    systems : constellation letters to use;  lever_arm_m : (3,) antenna in the body frame
    frame : local ENU frame (None until known: then the first fix's)
    footprints : the city model in ENU (``citymodel.footprints.Footprint``)
    lidar_path : bag / KITTI / PCD source, or None;  T_body_lidar : (4, 4) or None
    R_body_imu : (3, 3) or None;  satellites_csv : the simulator's signal labels, or None
    sim_dir : the simulated data set's folder, or None
    """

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
    footprints: list = field(default_factory=list)
    sim_dir: Path | None = None
    lidar_path: Path | None = None
    T_body_lidar: np.ndarray | None = None
    satellites_csv: Path | None = None
    R_body_imu: np.ndarray | None = None
    lidar_topic: str = "/lidar/points"
    imu_topic: str | None = "/imu/data"
    lidar_rate_hz: float = 10.0
    lidar_times: Path | None = None
    lidar_t0_ns: int = 0
    _imu: object = field(default=None, repr=False)

    @property
    def footprints_xy(self) -> list[np.ndarray]:
        return [f.xy_m for f in self.footprints]

    @property
    def has_lidar(self) -> bool:
        return self.lidar_path is not None and Path(self.lidar_path).exists()

    def platform(self, systems) -> Platform:
        """The platform for the constellations ``systems`` (the frame must be known)."""
        if self.frame is None:
            raise PgnssError(f"{self.rover_path}: no ENU frame (no snapshot fix and no dataset.enu_origin)")
        return Platform(self.frame, np.asarray(self.lever_arm_m, float), tuple(systems), self.T_body_lidar,
                        self.R_body_imu if self.R_body_imu is not None else np.eye(3))

    def imu(self):
        """The IMU stream of the LiDAR bag in the body frame (read once), or None."""
        if self._imu is None:
            self._imu = False
            if self.imu_topic and self.has_lidar and not _is_file_folder(Path(self.lidar_path)):
                from ..datasets.rosbag_source import read_imu
                from ..sensors.imu import ImuStream

                try:
                    self._imu = ImuStream.from_series(read_imu(self.lidar_path, self.imu_topic), self.R_body_imu)
                except InputFileError as exc:  # no IMU topic: attitude from the estimate
                    log.info("no IMU in %s (%s)", self.lidar_path, exc)
        return self._imu or None

    def lidar_events(self):
        """LiDAR frames as events (a generator over the source; read on demand)."""
        from ..navigation.sources import lidar_events

        return lidar_events(self.lidar_path, self.lidar_topic, self.lidar_rate_hz, self.lidar_times, self.lidar_t0_ns)


def simulated_dataset(scenario_path: Path, progress: Progress) -> Path:
    """The scenario's data set, simulated once and reused (keyed by the resolved scenario and the
    simulator's code: :func:`simulation_key`)."""
    from ..sim.scenario import load_scenario, scenario_to_yaml
    from ..sim.simulate import remove_stale_partials, simulate

    sc = load_scenario(scenario_path)
    key = simulation_key(scenario_to_yaml(sc))
    d = cache_dir() / "sim" / f"{sc.name}-{key}"
    if (d / "summary.json").exists():
        log.info("reusing the simulated data set in %s", d)
        return d
    d.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_partials(d.parent)  # of any interrupted simulation, not only this scenario's
    simulate(sc, d, lambda stage, f: progress(f"simulate: {stage}", f))
    return d


def load_dataset(cfg: RunConfig, progress: Progress | None = None) -> Dataset:
    """Read the data set a run configuration names (simulating it first when it is built in)."""
    progress = progress or (lambda stage, f: None)
    ds = cfg.dataset
    p = cfg.perception
    if ds.kind == DatasetKind.SIMULATED:
        d = simulated_dataset(ds.scenario, progress)
        frames = yaml.safe_load((d / "frames.yaml").read_text())
        o = frames["enu_origin"]
        frame = EnuFrame.at_geodetic(np.deg2rad(o["lat_deg"]), np.deg2rad(o["lon_deg"]), o["height_m"])
        from ..citymodel.footprints import read_geojson

        ext = frames["T_body_lidar"]
        return Dataset(
            name=cfg.run_name, rover_path=d / "rover.obs", rover=read_obs(d / "rover.obs"),
            nav=read_navs([d / "nav.rnx"]), base=read_obs(d / "base.obs"),
            base_pos_ecef_m=np.array(frames["base_antenna_ecef_m"]),
            truth=_read_truth(d / "truth.csv"), truth_label="simulator truth",
            systems="GC", lever_arm_m=np.array(frames["antenna_lever_arm_body_m"]), frame=frame,
            footprints=read_geojson(d / "city.geojson", frame), sim_dir=d, lidar_path=d / "sensors",
            T_body_lidar=pose_matrix(np.array(ext["rotation_matrix"]), np.array(ext["translation_m"])),
            satellites_csv=d / "satellites.csv", R_body_imu=_rotation_of(frames.get("T_body_imu")),
            lidar_topic=p.lidar_topic, imu_topic=p.imu_topic, lidar_rate_hz=ds.lidar_rate_hz)
    rover = read_obs(ds.rover_obs)
    nav = read_navs(ds.nav)
    base = read_obs(ds.base_obs) if ds.base_obs else None
    bpos = (np.array(ds.base_pos_ecef_m) if ds.base_pos_ecef_m is not None
            else (base.header.approx_pos_ecef_m if base is not None else None))
    if base is not None and bpos is None:
        raise PgnssError(f"{ds.base_obs}: no APPROX POSITION XYZ; give dataset.base_pos_ecef_m")
    truth = _read_truth(ds.truth) if ds.truth else None
    out = Dataset(cfg.run_name, ds.rover_obs, rover, nav, base, bpos, truth, ds.truth_label,
                  ds.systems, np.array(ds.lever_arm_m), None, lidar_topic=p.lidar_topic,
                  imu_topic=p.imu_topic, lidar_rate_hz=ds.lidar_rate_hz)
    if ds.enu_origin is not None:
        lat, lon, h = ds.enu_origin
        out.frame = EnuFrame.at_geodetic(np.deg2rad(lat), np.deg2rad(lon), h)
    elif ds.city_model is not None:
        x0 = rover.header.approx_pos_ecef_m
        if x0 is None or not np.any(x0):
            raise PgnssError(f"{ds.rover_obs}: no APPROX POSITION XYZ to place the city model; "
                             "give dataset.enu_origin")
        out.frame = EnuFrame.at(np.asarray(x0, float))
    if ds.city_model is not None:
        out.footprints = read_city_model(ds.city_model, out.frame, ds.city_default_height_m,
                                         ds.city_ground_height_m, ds.city_geoid_undulation_m)
    if ds.lidar is not None:
        if not Path(ds.lidar).exists():
            raise InputFileError(Path(ds.lidar), "LiDAR source not found (dataset.lidar)")
        out.lidar_path = Path(ds.lidar)
        ext = ds.T_body_lidar
        if ext is None:
            log.warning("dataset.T_body_lidar not given: the LiDAR is taken at the body origin, "
                        "axes aligned")
            ext = Extrinsic()
        out.T_body_lidar = pose_matrix(ext.rotation_matrix(), np.array(ext.translation_m, float))
        out.lidar_times = ds.lidar_times
        if ds.lidar_start_utc is not None:
            out.lidar_t0_ns = int(round(ds.lidar_start_utc.timestamp() * 1e6)) * 1000
        _check_lidar_span(out, ds.lidar_start_utc is not None)
    if ds.T_body_imu is not None:
        out.R_body_imu = ds.T_body_imu.rotation_matrix()
    return out


def _check_lidar_span(d: Dataset, start_given: bool) -> None:
    """A LiDAR source must share time with the GNSS: a folder of files needs an absolute time
    (``lidar_start_utc`` or a times file of UTC stamps), and the frames must overlap the epochs."""
    from datetime import datetime, timezone

    from ..datasets.lidar_files import frame_span
    from ..datasets.ros_messages import gps_to_unix_ns
    from ..gnss.time import gps_seconds

    first, last, absolute = frame_span(d.lidar_path, d.lidar_rate_hz, d.lidar_times,
                                       d.lidar_t0_ns if start_given else None)
    if not absolute:
        raise InputFileError(d.lidar_path, "the LiDAR files carry no absolute time, so they cannot be "
                             "lined up with the GNSS: give dataset.lidar_start_utc (the first frame's UTC "
                             "time; frames every 1/lidar_rate_hz s) or dataset.lidar_times (UTC Unix "
                             "seconds per frame)")
    t = gps_seconds(d.rover.epoch_week, d.rover.epoch_tow_s)
    if t.size == 0:
        return
    g0, g1 = gps_to_unix_ns(float(t[0])), gps_to_unix_ns(float(t[-1]))
    overlap = min(last, g1) - max(first, g0)
    if overlap <= 0:
        def iso(ns: int) -> str:
            return datetime.fromtimestamp(ns / 1e9, timezone.utc).strftime("%Y-%m-%d %H:%M:%S")

        raise InputFileError(d.lidar_path, f"LiDAR frames {iso(first)} - {iso(last)} UTC do not overlap the "
                             f"GNSS epochs {iso(g0)} - {iso(g1)} UTC ({d.rover_path.name}): check "
                             "dataset.lidar_start_utc / lidar_times")
    if overlap < 0.5 * (g1 - g0):
        log.warning("%s: the LiDAR frames cover %.0f %% of the GNSS time span", d.lidar_path,
                    100.0 * overlap / max(g1 - g0, 1))


def _read_truth(spec) -> Trajectory:
    from ..evaluation.trajectory_io import read_trajectory

    return read_trajectory(spec, truth=True)


def _rotation_of(ext: dict | None) -> np.ndarray | None:
    """Rotation of a frames.yaml extrinsic (``rotation_matrix``, else roll/pitch/yaw in degrees)."""
    if not ext:
        return None
    if "rotation_matrix" in ext:
        return np.array(ext["rotation_matrix"], float)
    return Extrinsic(**{k: ext[k] for k in ("translation_m", "rotation_rpy_deg") if k in ext}).rotation_matrix()


def read_city_model(path: Path, frame: EnuFrame, default_height_m: float,
                    ground_height_m: float | None = None, geoid_undulation_m: float = 0.0) -> list:
    """Footprints with heights from GeoJSON (``.geojson``/``.json``), an OpenStreetMap extract
    (``.osm``, ``.osm.pbf``, ``.pbf``), KML/KMZ extruded buildings or CityGML (``.gml``,
    ``.citygml``), chosen by the file name (``ground_height_m``: the ellipsoidal height KML
    buildings stand on; ``geoid_undulation_m``: N added to CityGML heights)."""
    name = Path(path).name.lower()
    if name.endswith((".gml", ".citygml")):
        from ..citymodel.citygml import read_citygml

        return read_citygml(path, frame, geoid_undulation_m)
    if name.endswith((".kml", ".kmz")):
        from ..citymodel.kml import read_kml

        fps = read_kml(path, frame, ground_height_m=ground_height_m)
        log.info("%s: %d buildings", path, len(fps))
        return fps
    if name.endswith((".osm", ".pbf", ".osm.bz2")):
        from ..citymodel.osm import read_osm_buildings

        b = read_osm_buildings(path, frame, default_height_m)
        log.info("%s: %d buildings (heights: %s); %d skipped", path, len(b.footprints),
                 ", ".join(f"{k} {v}" for k, v in sorted(b.height_sources.items())), len(b.skipped))
        return b.footprints
    from ..citymodel.footprints import read_geojson

    return read_geojson(path, frame)


def _is_file_folder(p: Path) -> bool:
    """A folder of KITTI .bin or PCD scans (no IMU in it), not a bag."""
    return p.is_dir() and (any(p.glob("*.bin")) or any(p.glob("*.pcd")))


__all__ = ["Dataset", "load_dataset", "simulated_dataset", "read_city_model", "cache_dir", "code_digest",
           "simulation_key"]
