"""``pgnss simulate``: build a scenario's world, fly its satellites, drive its rover, and write
the data set of DESIGN section 12 in real formats.

The output is written into a temporary sibling folder and renamed when complete, so an
interrupted run never leaves a folder that looks like a finished data set.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from ..citymodel.footprints import write_geojson
from ..citymodel.mesh import RayScene, TriangleMesh
from ..errors import PgnssError
from ..frames import EnuFrame, ecef_to_geodetic
from ..gnss.rinex import read_nav
from ..gnss.rinex.writer import ObsHeaderInfo, write_nav, write_obs
from ..gnss.time import gps_seconds, normalise
from ..datasets.ros_messages import LEAP_SECONDS, BagWriter, gps_to_unix_ns
from .city import TrueWorld, build_world
from .citymap import perturb_map
from .constellation import broadcast_records
from .gnss_signals import (SIGNAL_OF_SYSTEM, Environment, facade_materials, ReceiverTruth, SatelliteErrors,
                           simulate_receiver)
from .imu import euler_to_quat_xyzw, simulate_imu
from .lidar import LidarModel
from .scenario import Scenario, scenario_to_yaml
from .terrain import Terrain
from .traffic import make_traffic
from .trajectory import Trajectory

log = logging.getLogger("pgnss_graph.sim")

OUTPUT_FILES = ("scenario.yaml", "rover.obs", "base.obs", "nav.rnx", "sensors", "city.geojson",
                "truth.csv", "truth.tum", "satellites.csv", "frames.yaml", "truth_world.ply",
                "summary.json")


@dataclass
class SimulationSummary:
    out_dir: Path
    duration_s: float
    distance_m: float
    n_gnss_epochs: int
    n_lidar_frames: int
    min_points_per_frame: int
    mean_points_per_frame: float
    nlos_share: float
    excess_p05_m: float
    excess_max_m: float
    runtime_s: float


def _rpy_to_R(rpy_deg) -> np.ndarray:
    r, p, y = np.deg2rad(rpy_deg)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


_PARTIAL = re.compile(r"^\.(?P<name>.+)\.partial-(?P<pid>\d+)$")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    except OSError:
        return False
    return True


def remove_stale_partials(folder: Path, name: str | None = None) -> list[Path]:
    """Remove the ``.<name>.partial-<pid>`` folders an interrupted simulation left in ``folder``
    (only those whose process is no longer alive; ``name``: only that data set's)."""
    removed = []
    if not folder.is_dir():
        return removed
    for d in folder.iterdir():
        m = _PARTIAL.match(d.name)
        if m is None or not d.is_dir() or (name is not None and m["name"] != name):
            continue
        if int(m["pid"]) != os.getpid() and not _pid_alive(int(m["pid"])):
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
            log.info("removed %s (left by an interrupted simulation)", d)
    return removed


def _prepare_out_dir(out_dir: Path) -> Path:
    from ..errors import OutputError
    from ..io.solution_files import check_writable_folder

    if out_dir.exists():
        if not out_dir.is_dir():
            raise OutputError(out_dir, "exists and is not a folder")
        if any(out_dir.iterdir()):
            raise OutputError(out_dir, "output folder exists and is not empty (choose another "
                                       "--out or remove it)")
    check_writable_folder(out_dir.parent)  # the data set is built next to it and renamed
    remove_stale_partials(out_dir.parent, out_dir.name)
    tmp = out_dir.parent / f".{out_dir.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir(parents=True)
    except OSError as exc:
        raise OutputError(out_dir, f"cannot create the data set folder ({exc.strerror})") from None
    return tmp


def simulate(sc: Scenario, out_dir: str | Path,
             progress: Callable[[str, float], None] | None = None) -> SimulationSummary:
    """Simulate ``sc`` and write its data set to ``out_dir`` (which must not hold files).

    ``progress(stage, fraction)`` is called as the work advances (for progress bars).
    """
    t_start = time.perf_counter()
    out = Path(out_dir).absolute()  # '--out .' has no name to build a sibling folder from
    tmp = _prepare_out_dir(out)
    try:
        summary = _simulate_into(sc, tmp, progress or (lambda stage, f: None))
        if out.exists():  # an empty folder the user made (perhaps the current one): fill it
            for entry in tmp.iterdir():
                entry.rename(out / entry.name)
            tmp.rmdir()
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    summary.out_dir = Path(out_dir)
    summary.runtime_s = time.perf_counter() - t_start
    (out / "summary.json").write_text(json.dumps({k: (str(v) if isinstance(v, Path) else v)
                                                  for k, v in summary.__dict__.items()}, indent=2))
    return summary


def _generators(sc: Scenario) -> list[np.random.Generator]:
    # Children are fixed by index: spawning more keeps the first ones (and the worlds they drew).
    return [np.random.default_rng(s) for s in np.random.SeedSequence(sc.seed).spawn(12)]


def scenario_frame(sc: Scenario) -> EnuFrame:
    """The scenario's local ENU frame (origin at ``sc.origin``)."""
    return EnuFrame.at_geodetic(np.deg2rad(sc.origin.lat_deg), np.deg2rad(sc.origin.lon_deg),
                                sc.origin.height_m)


def true_world(sc: Scenario) -> TrueWorld:
    """The true world exactly as :func:`simulate` builds it for ``sc`` (for evaluation and
    analysis: the estimators never see it)."""
    g = _generators(sc)
    return _build_world(sc, g[0], g[11])


def _build_world(sc: Scenario, r_city: np.random.Generator, r_terrain: np.random.Generator) -> TrueWorld:
    terrain = (Terrain(sc.city.terrain_max_grade, sc.city.terrain_wavelength_m, r_terrain)
               if sc.city.terrain_max_grade > 0 else None)
    return build_world(sc.city, r_city, scenario_frame(sc), terrain)


def _simulate_into(sc: Scenario, d: Path, progress: Callable[[str, float], None]) -> SimulationSummary:
    r_city, r_map, r_traj, r_traffic, r_const, r_err, r_rover, r_base, r_lidar, r_imu, r_material, r_terrain = (
        _generators(sc))
    frame = scenario_frame(sc)
    progress("world", 0.0)
    world = _build_world(sc, r_city, r_terrain)
    terrain = world.terrain if not world.terrain.flat else None
    city_map = perturb_map(world.lots, sc.map_errors, r_map, terrain)

    # Rover loop and the lanes it uses.
    v = sc.vehicle
    rover_lanes: set[tuple[int, float]] = set()
    if v.waypoints_enu_m:
        corners = np.array(v.waypoints_enu_m, float)
    else:
        g = world.grid
        bx, by = v.loop_start_block
        lx, ly = v.loop_blocks
        x0, x1 = g.x_coords_m[bx], g.x_coords_m[bx + lx]
        y0, y1 = g.y_coords_m[by], g.y_coords_m[by + ly]
        o = v.lane_offset_left_m
        corners = np.array([[x0 + o, y0 + o], [x1 - o, y0 + o], [x1 - o, y1 - o], [x0 + o, y1 - o]])
        rover_lanes = {(0, y0 + o), (1, x1 - o), (0, y1 - o), (1, x0 + o)}
    _check_loop_inside(world, corners)
    traj = Trajectory(corners, v, r_traj, terrain)
    duration = traj.duration_s
    vehicles = make_traffic(sc.traffic, world.grid, rover_lanes, r_traffic)
    vehicles.terrain = terrain

    # Satellites: broadcast records written to nav.rnx and read back as the truth orbits.
    g_cfg = sc.gnss
    sat, tocw, toct, cols = broadcast_records(g_cfg.systems, g_cfg.start_gps_week, g_cfg.start_tow_s,
                                              duration, r_const)
    iono_alpha = np.array([1.1176e-08, 7.4506e-09, -5.9605e-08, -5.9605e-08])
    iono_beta = np.array([9.0112e04, 1.6384e04, -1.9661e05, -6.5536e04])
    write_nav(d / "nav.rnx", sat, tocw, toct, cols, {"GPS": (iono_alpha, iono_beta)}, LEAP_SECONDS)
    nav = read_nav(d / "nav.rnx", strict=True)
    sats = np.unique(nav.eph.sat)
    errors = SatelliteErrors(sats, g_cfg, r_err)

    solid = RayScene(world.solid)
    foliage = RayScene(world.foliage)
    env = Environment(frame, solid, foliage, world.walls, vehicles,
                      facade_materials(world, g_cfg.facade_materials, r_material))
    ext = sc.extrinsics
    lever = np.array(ext.antenna_lever_arm_m)

    def rover_antenna(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = traj.sample(t)
        r = m.R_enu_body()
        arm = np.einsum("nij,j->ni", r, lever)
        vel = m.vel_enu_m_s + np.einsum("nij,nj->ni", r, np.cross(m.omega_body_rad_s, lever))
        return frame.to_ecef(m.pos_enu_m + arm), vel @ frame.R_enu_ecef

    base_ecef = frame.to_ecef(np.array(g_cfg.base_offset_enu_m))

    def base_antenna(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.repeat(base_ecef[None, :], t.size, 0), np.zeros((t.size, 3))

    n_ep = int(np.floor(duration * g_cfg.rate_hz)) + 1
    rover = simulate_receiver(nav, sats, errors, g_cfg, env, rover_antenna, g_cfg.rover_clock,
                              g_cfg.code_sigma_at_45dbhz_m, 0.0, duration, r_rover,
                              lambda k: progress("gnss", k / n_ep))
    base_env = Environment(frame, None, None, None, None)
    base = simulate_receiver(nav, sats, errors, g_cfg, base_env, base_antenna, g_cfg.base_clock,
                             g_cfg.base_code_sigma_m, 3.0, duration, r_base)
    start = (g_cfg.start_gps_week, g_cfg.start_tow_s)
    approx = frame.to_ecef(np.array([corners[0, 0], corners[0, 1], 0.0]))
    _write_receiver(d / "rover.obs", rover, start, "ROVER", approx + 10.0, g_cfg.rate_hz)
    _write_receiver(d / "base.obs", base, start, "BASE", base_ecef, g_cfg.rate_hz)
    _write_truth_csv(d / "truth.csv", rover, start)
    _write_satellites_csv(d / "satellites.csv", rover, start)

    # LiDAR and IMU into a ROS2 bag.
    R_bl = _rpy_to_R(ext.lidar_rpy_deg)
    lidar = LidarModel(sc.lidar, R_bl, np.array(ext.lidar_translation_m))
    lat0, _, _ = ecef_to_geodetic(frame.origin_ecef_m)
    imu = (simulate_imu(sc.imu, traj, duration, float(lat0), r_imu, world.walls)
           if sc.imu.enabled else None)
    t0_gps = float(gps_seconds(*start))
    bag = BagWriter(d / "sensors")
    n_frames = int(np.floor(duration * sc.lidar.rate_hz)) if sc.lidar.enabled else 0
    pts = []
    imu_i = 0
    lidar_scene = RayScene(world.lidar_mesh) if n_frames else None
    if imu is not None:
        cov_a = np.diag(np.full(3, imu.acc_sigma_m_s2**2)).ravel()
        cov_w = np.diag(np.full(3, imu.gyro_sigma_rad_s**2)).ravel()
        cov_q = np.diag(np.array(imu.att_sigma_rad) ** 2).ravel()

    def flush_imu(until_s: float) -> None:
        nonlocal imu_i
        if imu is None:
            return
        while imu_i < imu.t_s.size and imu.t_s[imu_i] < until_s:
            bag.write_imu(gps_to_unix_ns(t0_gps + imu.t_s[imu_i]), "imu_link", imu.quat_xyzw[imu_i],
                          imu.gyro_rad_s[imu_i], imu.acc_m_s2[imu_i], cov_q, cov_w, cov_a)
            imu_i += 1

    try:
        for k in range(n_frames):
            progress("lidar", k / max(n_frames, 1))
            t = k / sc.lidar.rate_hz
            flush_imu(t)
            fr = lidar.scan(t, traj, lidar_scene, vehicles, r_lidar)
            pts.append(fr.n_points)
            bag.write_points(gps_to_unix_ns(t0_gps + t), "lidar",
                             {"x": fr.x, "y": fr.y, "z": fr.z, "intensity": fr.intensity,
                              "ring": fr.ring, "time": fr.time})
        flush_imu(np.inf)
    finally:
        bag.close()

    # Truth poses (body in ENU) at 10 Hz, map, world mesh, frames, resolved scenario.
    t_tum = np.arange(0.0, duration + 1e-9, 0.1)
    m = traj.sample(t_tum)
    q = euler_to_quat_xyzw(m.roll_rad, m.pitch_rad, m.yaw_rad)
    with open(d / "truth.tum", "w") as f:
        f.write("# t_gps_s x_enu_m y_enu_m z_enu_m qx qy qz qw  (body frame in ENU, frames.yaml)\n")
        for i in range(t_tum.size):
            p_, qq = m.pos_enu_m[i], q[i]
            f.write(f"{t0_gps + t_tum[i]:.6f} {p_[0]:.4f} {p_[1]:.4f} {p_[2]:.4f} "
                    f"{qq[0]:.9f} {qq[1]:.9f} {qq[2]:.9f} {qq[3]:.9f}\n")
    write_geojson(d / "city.geojson", city_map, frame, sc.origin.height_m)
    TriangleMesh.merge([world.solid, world.foliage]).write_ply(d / "truth_world.ply")
    _write_frames(d / "frames.yaml", sc, frame, base_ecef, R_bl)
    (d / "scenario.yaml").write_text(scenario_to_yaml(sc))

    nlos = rover.state != "los"
    exc = rover.excess_m[nlos]
    pts_arr = np.array(pts) if pts else np.zeros(1, int)
    return SimulationSummary(
        out_dir=d, duration_s=float(duration), distance_m=float(traj.distance_m), n_gnss_epochs=int(rover.tag_s.size),
        n_lidar_frames=int(n_frames), min_points_per_frame=int(pts_arr.min()),
        mean_points_per_frame=float(pts_arr.mean()), nlos_share=float(nlos.mean()) if nlos.size else 0.0,
        excess_p05_m=float(np.percentile(exc, 5)) if exc.size else 0.0,
        excess_max_m=float(exc.max()) if exc.size else 0.0, runtime_s=0.0)


def _check_loop_inside(world, corners: np.ndarray) -> None:
    if world.grid is not None:
        x0, x1, y0, y1 = world.grid.bounds
    else:
        allxy = np.vstack([b.xy_m for b in world.buildings])
        (x0, y0), (x1, y1) = allxy.min(axis=0) - 200.0, allxy.max(axis=0) + 200.0
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    if lo[0] < x0 - 1 or lo[1] < y0 - 1 or hi[0] > x1 + 1 or hi[1] > y1 + 1:
        raise PgnssError(f"the vehicle loop ({lo.round(1)} to {hi.round(1)} m ENU) leaves the city "
                         f"({x0:.0f}..{x1:.0f} E, {y0:.0f}..{y1:.0f} N)")


def _epoch_time(start: tuple[int, float], t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return normalise(np.full(np.shape(t_s), start[0]), start[1] + np.asarray(t_s))


def _write_receiver(path: Path, r: ReceiverTruth, start, name: str, approx: np.ndarray,
                    rate_hz: float) -> None:
    codes = {s: list(SIGNAL_OF_SYSTEM[s]) for s in sorted(set(x[0] for x in r.rec_sat), key="GC".index)}
    values: dict[str, np.ndarray] = {}
    sysarr = r.rec_sat.astype("<U1")
    for s, (c, l, dop, snr) in SIGNAL_OF_SYSTEM.items():
        m = sysarr == s
        for code, arr in ((c, r.pr_m), (l, r.phase_cyc), (dop, r.doppler_hz), (snr, r.cn0_dbhz)):
            values[code] = np.where(m, arr, np.nan)
    lli = {SIGNAL_OF_SYSTEM[s][1]: np.where(sysarr == s, r.lli, 0) for s in SIGNAL_OF_SYSTEM}
    ssi = np.clip((r.cn0_dbhz / 6.0).astype(int), 1, 9)
    week, tow = _epoch_time(start, r.tag_s)
    info = ObsHeaderInfo(name, approx, codes, 1.0 / rate_hz,
                         comments=["simulated by pgnss_graph (pgnss simulate)"])
    write_obs(path, info, week, tow, r.rec_epoch, r.rec_sat, values, lli, ssi)


def _write_truth_csv(path: Path, r: ReceiverTruth, start) -> None:
    week, tow = _epoch_time(start, r.t_true_s)
    lat, lon, h = ecef_to_geodetic(r.antenna_ecef_m)
    with open(path, "w") as f:
        f.write("gps_week,tow_s,x_m,y_m,z_m,lat_deg,lon_deg,height_m\n")
        for i in range(week.size):
            x, y, z = r.antenna_ecef_m[i]
            f.write(f"{week[i]},{tow[i]:.6f},{x:.4f},{y:.4f},{z:.4f},{np.rad2deg(lat[i]):.9f},"
                    f"{np.rad2deg(lon[i]):.9f},{h[i]:.4f}\n")


def _write_satellites_csv(path: Path, r: ReceiverTruth, start) -> None:
    week, tow = _epoch_time(start, r.tag_s)
    with open(path, "w") as f:
        # state: the path tracked; los: the geometric line of sight; path_cn0_dbhz: the tracked
        # path alone (cn0_dbhz is what the receiver reports: all paths within a chip).
        f.write("gps_week,tow_s,sat,state,excess_m,cn0_dbhz,los,multipath_m,path_cn0_dbhz,n_paths\n")
        for i in range(r.rec_sat.size):
            e = r.rec_epoch[i]
            f.write(f"{week[e]},{tow[e]:.3f},{r.rec_sat[i]},{r.state[i]},{r.excess_m[i]:.3f},"
                    f"{r.cn0_dbhz[i]:.2f},{'blocked' if r.los_blocked[i] else 'clear'},"
                    f"{r.multipath_m[i]:.3f},{r.path_cn0_dbhz[i]:.2f},{r.n_paths[i]}\n")


def _write_frames(path: Path, sc: Scenario, frame: EnuFrame, base_ecef: np.ndarray,
                  R_body_lidar: np.ndarray) -> None:
    ext = sc.extrinsics
    doc = {
        "enu_origin": {"lat_deg": sc.origin.lat_deg, "lon_deg": sc.origin.lon_deg,
                       "height_m": sc.origin.height_m,
                       "ecef_m": [round(float(v), 4) for v in frame.origin_ecef_m]},
        "body_frame": "x forward, y left, z up (ROS REP-103); truth.tum holds T_enu_body",
        "T_body_lidar": {"translation_m": list(ext.lidar_translation_m),
                         "rotation_rpy_deg": list(ext.lidar_rpy_deg),
                         "rotation_matrix": np.round(R_body_lidar, 12).tolist()},
        "T_body_imu": {"translation_m": list(ext.imu_translation_m), "rotation_rpy_deg": [0, 0, 0]},
        "antenna_lever_arm_body_m": list(ext.antenna_lever_arm_m),
        "base_antenna_ecef_m": [round(float(v), 4) for v in base_ecef],
        "time": {"gnss": "GPS time (RINEX epochs are receiver-clock tags)",
                 "ros_stamps": "UTC Unix time; GPST = UTC + leap_seconds",
                 "leap_seconds": LEAP_SECONDS,
                 "lidar_stamp": "start of the sweep; point field 'time' = seconds after the stamp",
                 "truth_tum_t": "GPS seconds since 1980-01-06"},
        "topics": {"lidar": "/lidar/points", "imu": "/imu/data"},
        "lidar": {"n_beams": sc.lidar.n_beams, "vertical_fov_deg": list(sc.lidar.vertical_fov_deg),
                  "columns": sc.lidar.columns, "rate_hz": sc.lidar.rate_hz,
                  "max_range_m": sc.lidar.max_range_m, "rotation": "clockwise seen from above"},
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
