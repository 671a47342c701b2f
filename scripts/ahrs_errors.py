"""Heading / roll / pitch errors of the simulator's AHRS modes on a scenario's true trajectory.

Builds the scenario's world and trajectory exactly as ``pgnss simulate`` does (same seeds), then
runs ``simulate_imu`` once per ``imu.ahrs.heading`` mode and prints mean |error|, p95 and max
(deg) of each angle, and the time ``simulate_imu`` took.

    .venv/bin/python scripts/ahrs_errors.py [SCENARIO.yaml | NAME]
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main(argv: list[str]) -> None:
    from pgnss_graph.frames import EnuFrame
    from pgnss_graph.sim.ahrs import wrap_pi
    from pgnss_graph.sim.city import build_world
    from pgnss_graph.sim.imu import simulate_imu
    from pgnss_graph.sim.scenario import AhrsHeading, load_scenario
    from pgnss_graph.sim.trajectory import Trajectory
    from scipy.spatial.transform import Rotation

    sc = load_scenario(argv[0] if argv else None)
    seeds = np.random.SeedSequence(sc.seed).spawn(10)
    r_city, r_traj, r_imu = (np.random.default_rng(seeds[i]) for i in (0, 2, 9))
    lat = np.deg2rad(sc.origin.lat_deg)
    frame = EnuFrame.at_geodetic(lat, np.deg2rad(sc.origin.lon_deg), sc.origin.height_m)
    world = build_world(sc.city, r_city, frame)
    traj = Trajectory(_corners(sc, world), sc.vehicle, r_traj)
    print(f"{sc.name}: {traj.duration_s:.0f} s, {traj.distance_m:.0f} m, grade {sc.imu.grade.value}")
    print("| mode | heading mean / p95 / max | roll mean / p95 / max | pitch mean / p95 / max "
          "| stated sigma r / p / y | simulate_imu s |")
    print("|---|---|---|---|---|---|")
    for mode in AhrsHeading:
        cfg = sc.imu.model_copy(deep=True)
        cfg.ahrs.heading = mode
        rng = np.random.default_rng(seeds[9])
        t0 = time.perf_counter()
        imu = simulate_imu(cfg, traj, traj.duration_s, float(lat), rng, world.walls)
        dt = time.perf_counter() - t0
        m = traj.sample(imu.t_s)
        ypr = Rotation.from_quat(imu.quat_xyzw).as_euler("ZYX")
        cells = []
        for est, true in ((ypr[:, 0], m.yaw_rad), (ypr[:, 2], m.roll_rad), (ypr[:, 1], m.pitch_rad)):
            e = np.abs(np.rad2deg(wrap_pi(est - true)))
            cells.append(f"{e.mean():.2f} / {np.percentile(e, 95):.2f} / {e.max():.2f}")
        if mode == AhrsHeading.NONE:
            cells[0] = "(none: " + cells[0] + ")"
        sig = "/".join(f"{np.rad2deg(s):.2f}" for s in imu.att_sigma_rad)
        print(f"| {mode.value} | " + " | ".join(cells) + f" | {sig} | {dt:.2f} |")
    del r_imu


def _corners(sc, world) -> np.ndarray:
    """The rover loop's corners, as ``sim.simulate`` draws them."""
    v = sc.vehicle
    if v.waypoints_enu_m:
        return np.array(v.waypoints_enu_m, float)
    g = world.grid
    (bx, by), (lx, ly), o = v.loop_start_block, v.loop_blocks, v.lane_offset_left_m
    x0, x1 = g.x_coords_m[bx], g.x_coords_m[bx + lx]
    y0, y1 = g.y_coords_m[by], g.y_coords_m[by + ly]
    return np.array([[x0 + o, y0 + o], [x1 - o, y0 + o], [x1 - o, y1 - o], [x0 + o, y1 - o]])


if __name__ == "__main__":
    main(sys.argv[1:])
