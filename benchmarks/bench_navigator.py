"""The navigator live, on one core: real-time factor, per-epoch latency, and the batch's cost.

Each configuration streams the same events (GNSS epochs, 10 Hz LiDAR frames read from the bag,
100 Hz IMU) through a navigator computing everything itself, as a live system would: KISS-ICP
on every frame, walls, features and the scan-to-model match at every epoch, the NLOS
decisions, iSAM2. The process is pinned to one CPU. The baseline in the same run is the
GNSS-only navigator (no LiDAR), so the table shows what the LiDAR front end costs; the offline
batch on the fusion navigator's records is timed too.

    real-time factor = data duration / processing time      (>= 2 is the target)

Usage:  .venv/bin/python benchmarks/bench_navigator.py [CONFIG] [--seconds S] [--all-cores]
        (CONFIG: a run configuration or built-in name; default the built-in urban canyon)
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def _stream(nav, events) -> tuple[float, float]:
    """(processing seconds, data seconds) of pushing every event."""
    t0 = time.perf_counter()
    first = last = None
    for ev in events:
        nav.push(ev)
        first = ev.t_s if first is None else first
        last = ev.t_s
    return time.perf_counter() - t0, float(last - first)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", default="run_urban_canyon")
    ap.add_argument("--seconds", type=float, default=None, help="only the first S seconds of the drive")
    ap.add_argument("--all-cores", action="store_true", help="do not pin the process to one CPU")
    a = ap.parse_args()
    if not a.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import pgnss_graph as pg
    from pgnss_graph.navigation.batch import OfflineBatch

    ds = pg.load_dataset(a.config)
    g = ds.gnss()
    t_end = None if a.seconds is None else g.events[0].t_s + a.seconds
    ds.data.imu()  # read the IMU topic once, outside the timings (a live driver streams it)
    rows = []
    print(f"{ds.name}: {'whole drive' if t_end is None else f'first {a.seconds:.0f} s'}, "
          f"{'one core' if not a.all_cores else 'all cores'}", file=sys.stderr)
    navs = {}
    for label, kind, lidar in (("gnss navigator, no LiDAR (baseline)", "gnss", False),
                               ("gnss navigator + LiDAR NLOS", "gnss", True),
                               ("fusion navigator (odometry, walls, matching)", "fusion", True)):
        if lidar and not ds.has_lidar:
            continue
        s = pg.navigator_settings(ds, kind)
        if not lidar:
            s = s.model_copy(update={"lidar_nlos": False})
        nav = pg.navigator(ds, kind, settings=s) if lidar else pg.navigator(ds, kind, settings=s, lidar=False)
        proc, dur = _stream(nav, ds.events(lidar=lidar, t_end_s=t_end))
        lat = np.array([h.latency_s for h in nav.history if np.isfinite(h.latency_s)])
        err = pg.evaluate(nav.trajectory(), ds.truth).h_mean_m if ds.truth is not None else float("nan")
        per_frame = getattr(nav.lidar, "seconds_per_frame", float("nan")) if nav.lidar is not None else float("nan")
        rows.append((label, proc, dur, np.percentile(lat, 50), np.percentile(lat, 95), per_frame, err))
        navs[kind] = nav
        print(f"  {label}: {proc:.1f} s for {dur:.1f} s of data", file=sys.stderr)
    base = rows[0][1]
    print(f"\n{'configuration':48s} {'proc s':>8s} {'data s':>7s} {'RT factor':>10s} {'lat p50 ms':>11s} "
          f"{'lat p95 ms':>11s} {'KISS ms/frame':>14s} {'H mean m':>9s} {'vs baseline':>12s}")
    for label, proc, dur, p50, p95, pf, err in rows:
        print(f"{label:48s} {proc:8.1f} {dur:7.1f} {dur / proc:9.2f}x {1e3 * p50:11.1f} {1e3 * p95:11.1f} "
              f"{1e3 * pf:14.1f} {err:9.2f} {proc / base:11.2f}x")
    if "fusion" in navs:
        t0 = time.perf_counter()
        b = OfflineBatch(navs["fusion"], "fusion_batch").solve(navs["fusion"].footprints,
                                                               passes=navs["fusion"].s.fusion.batch_passes,
                                                               redecide=True, rematch=True)
        bt = time.perf_counter() - t0
        err = pg.evaluate(b, ds.truth).h_mean_m if ds.truth is not None else float("nan")
        print(f"{'fusion_batch on the navigator records (offline)':48s} {bt:8.1f} {rows[-1][2]:7.1f} "
              f"{rows[-1][2] / bt:9.2f}x {'':11s} {'':11s} {'':14s} {err:9.2f} {bt / base:11.2f}x")


if __name__ == "__main__":
    main()
