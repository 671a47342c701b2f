"""Perception benchmark: frames per second of the wall detection on 32-beam frames, per stage.

Frames come from a simulated data set (the short test scenario, simulated into a temporary
folder unless --data points at one) and from the real UrbanNav scan when present. The baseline
in the same run is clustering at full resolution (no voxel downsampling).

Usage:  .venv/bin/python benchmarks/bench_perception.py [--data SIMULATED_DIR] [--frames 50]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data")
    ap.add_argument("--frames", type=int, default=50)
    a = ap.parse_args()
    from pgnss_graph.datasets.rosbag_source import iter_pointclouds
    from pgnss_graph.perception.frontend import detect_walls
    from pgnss_graph.perception.segmentation import (SegmentationConfig, clean, cluster_points,
                                                      ground_mask)
    from pgnss_graph.perception.surfaces import SurfaceConfig, walls_in_cluster

    from _data import short_dataset

    d = short_dataset(a.data)
    frames = []
    for k, fr in enumerate(iter_pointclouds(d / "sensors")):
        if k % 3 == 0:
            frames.append(fr.points)
        if len(frames) >= a.frames:
            break
    seg, surf = SegmentationConfig(), SurfaceConfig()
    stages = {"ground": [], "clusters": [], "walls": [], "total": [], "full-res clusters": []}
    for p in frames:
        t0 = time.perf_counter()
        q = clean(p, seg.max_range_m)
        g, _ = ground_mask(q, seg)
        t1 = time.perf_counter()
        cl = cluster_points(q[~g], seg)
        t2 = time.perf_counter()
        [w for c in cl for w in walls_in_cluster(c, surf)]
        t3 = time.perf_counter()
        stages["ground"].append(t1 - t0)
        stages["clusters"].append(t2 - t1)
        stages["walls"].append(t3 - t2)
        stages["total"].append(t3 - t0)
    full = SegmentationConfig(voxel_m=0.01)
    for p in frames[:10]:
        q = clean(p, seg.max_range_m)
        g, _ = ground_mask(q, seg)
        t0 = time.perf_counter()
        cluster_points(q[~g], full)
        stages["full-res clusters"].append(time.perf_counter() - t0)
    n_pts = statistics.median(len(p) for p in frames)
    print(f"{len(frames)} simulated 32-beam frames, median {n_pts:.0f} points")
    print(f"{'stage':20s} {'median (ms)':>12s} {'p95 (ms)':>10s}")
    for k, v in stages.items():
        print(f"{k:20s} {1e3 * statistics.median(v):12.1f} {1e3 * np.percentile(v, 95):10.1f}")
    tot = statistics.median(stages["total"])
    print(f"wall detection: {1 / tot:.1f} frames/s; clustering speed-up of the {seg.voxel_m} m voxel grid "
          f"over full resolution: "
          f"{statistics.median(stages['full-res clusters']) / statistics.median(stages['clusters']):.1f}x")
    print("pgnss run processes one frame per GNSS epoch (1 of 10 at 10 Hz LiDAR / 1 Hz GNSS).")
    real = ROOT / ".." / "shared" / "data" / "urbannav-hk-lidar-frame" / "2.pcd"
    if real.exists():
        from pgnss_graph.open3d_loader import open3d

        pts = open3d().t.io.read_point_cloud(str(real)).point.positions.numpy()
        t0 = time.perf_counter()
        fw = detect_walls(pts, seg, surf)
        print(f"real UrbanNav scan ({len(pts)} points): {1e3 * (time.perf_counter() - t0):.0f} ms, "
              f"{len(fw.walls)} walls")


if __name__ == "__main__":
    main()
