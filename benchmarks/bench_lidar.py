"""LiDAR front-end benchmark: KISS-ICP odometry, features and scan-to-model matching, as the
navigator's live LiDAR (``navigation.lidar.LiveLidar``, ``CityModelMatcher``) computes them.

Frames come from a simulated data set (the short test scenario, simulated into a temporary
folder unless --data points at one). The baseline in the same run is KISS-ICP itself with its
default configuration and no deskewing, on the same frames (so the table shows what our wrapper
and deskewing cost). The front end's throughput counts odometry on every frame plus one
feature extraction and one scan-to-model match per GNSS epoch (1 of 10 frames at 10 Hz / 1 Hz:
the decimation the pipeline applies).

Usage:  .venv/bin/python benchmarks/bench_lidar.py [--data SIMULATED_DIR] [--frames 150]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data")
    ap.add_argument("--frames", type=int, default=150)
    a = ap.parse_args()
    import gtsam
    import yaml
    from kiss_icp.config import load_config
    from kiss_icp.kiss_icp import KissICP

    from pgnss_graph.citymodel.footprints import read_geojson
    from pgnss_graph.datasets.rosbag_source import iter_pointclouds
    from pgnss_graph.datasets.ros_messages import unix_ns_to_gps
    from pgnss_graph.frames import EnuFrame
    from pgnss_graph.navigation.events import LidarEvent
    from pgnss_graph.navigation.lidar import LidarProducts, LiveLidar
    from pgnss_graph.navigation.matching import CityModelMatcher
    from pgnss_graph.platform import pose_matrix

    from _data import short_dataset

    d = short_dataset(a.data)
    frames = []
    for fr in iter_pointclouds(d / "sensors"):
        frames.append(fr)
        if len(frames) >= a.frames:
            break
    n_pts = np.mean([len(f.points) for f in frames])
    t_fr = np.array([unix_ns_to_gps(f.stamp_ns) for f in frames])
    t_ep = np.arange(np.ceil(t_fr[0]) + 0.0, t_fr[-1] - 0.05, 1.0)
    fr_yaml = yaml.safe_load((d / "frames.yaml").read_text())
    tl = fr_yaml["T_body_lidar"]
    T_bl = pose_matrix(np.array(tl["rotation_matrix"]), np.array(tl["translation_m"]))

    # baseline: KISS-ICP as shipped (voxel = max range / 100), no deskew
    cfg = load_config(None)
    cfg.data.deskew = False
    cfg.mapping.voxel_size = cfg.data.max_range / 100.0
    odo = KissICP(cfg)
    t0 = time.perf_counter()
    for f in frames:
        odo.register_frame(np.asarray(f.points, float), np.zeros(0))
    base_s = (time.perf_counter() - t0) / len(frames)

    # ours: the navigator's live LiDAR (deskewed, 1.5 m voxels), registration only
    live = LiveLidar(T_bl, products=LidarProducts(walls=False, scan=True))
    t0 = time.perf_counter()
    epochs = {}
    e = 0
    for i, f in enumerate(frames):
        while e < t_ep.size and t_ep[e] < t_fr[i] - 1e-6:
            epochs[e] = None
            e += 1
        live.on_frame(LidarEvent(t_fr[i], f, i))
    ours_s = (time.perf_counter() - t0) / len(frames)
    # features + scan grid of each epoch's frame (what the navigator computes at an epoch)
    products, feat_t = {}, []
    live2 = LiveLidar(T_bl, products=LidarProducts(walls=False, scan=True))
    e = 0
    for i, f in enumerate(frames):
        while e < t_ep.size and t_ep[e] < t_fr[i] - 1e-6:
            t0 = time.perf_counter()
            products[e] = live2.at_epoch(float(t_ep[e]))
            feat_t.append(time.perf_counter() - t0)
            e += 1
        live2.on_frame(LidarEvent(t_fr[i], f, i))
    feat_s = float(np.mean(feat_t)) if feat_t else float("nan")

    o = fr_yaml["enu_origin"]
    frame = EnuFrame.at_geodetic(np.deg2rad(o["lat_deg"]), np.deg2rad(o["lon_deg"]), o["height_m"])
    matcher = CityModelMatcher(read_geojson(d / "city.geojson", frame), T_bl)
    tum = np.loadtxt(d / "truth.tum")
    ok, n = 0, 0
    t0 = time.perf_counter()
    for k, t in enumerate(t_ep):
        le = products.get(k)
        if le is None:
            continue
        j = int(np.argmin(np.abs(tum[:, 0] - t)))
        q = tum[j, 4:8]
        guess = gtsam.Pose3(gtsam.Rot3.Quaternion(q[3], q[0], q[1], q[2]), gtsam.Point3(*tum[j, 1:4]))
        d_ep_fr = live2.epoch_to_frame(float(t), le.t_ref_s)
        pm = matcher.match(k, le, d_ep_fr if d_ep_fr is not None else np.eye(4), guess)
        n += 1
        ok += bool(pm is not None and pm.ok)
    match_s = (time.perf_counter() - t0) / max(n, 1)

    per_epoch = 10  # frames per GNSS epoch (10 Hz LiDAR, 1 Hz GNSS)
    front_s = ours_s + (feat_s + match_s) / per_epoch
    print(f"{len(frames)} frames of {n_pts:.0f} points, {len(t_ep)} GNSS epochs ({ok} matches accepted)\n")
    print(f"{'stage':38s} {'ms':>8s} {'per':>10s} {'vs baseline':>12s}")
    rows = [("KISS-ICP default, no deskew (baseline)", base_s, "frame"), ("odometry (ours, deskewed)", ours_s, "frame"),
            ("features (Shetty eqs 2-14)", feat_s, "epoch"), ("scan-to-model match", match_s, "epoch"),
            ("front end, amortised", front_s, "frame")]
    for name, s, per in rows:
        print(f"{name:38s} {1e3 * s:8.1f} {per:>10s} {s / base_s:11.2f}x")
    print(f"\nfront end: {1.0 / front_s:.1f} frames/s (odometry every frame, matching 1 in {per_epoch})")


if __name__ == "__main__":
    main()
