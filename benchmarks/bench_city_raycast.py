"""City-model ray-casting benchmark: the robust per-epoch decision of the city methods against
the real TST KML (hk-tst-20210517), for about 30 satellites.

Per epoch the decision casts each line of sight from the prediction and from 16 candidates
around it (rings at one and two sigma), then computes the floors (``navigation.nlos``). The
baseline in the same run is one cast from the prediction alone (17 times fewer rays). Antenna
positions are the drive's truth; satellite directions are 30 spread over the sky.

Usage:  .venv/bin/python benchmarks/bench_city_raycast.py [--epochs 200]   (bound: <= 20 ms/epoch)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data" / "hk-tst-20210517"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--sats", type=int, default=30)
    a = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"{DATA} is absent: this benchmark needs the TST KML")
    from pgnss_graph.citymodel.kml import read_kml
    from pgnss_graph.evaluation.trajectory_io import read_trajectory
    from pgnss_graph.frames import EnuFrame
    from pgnss_graph.navigation.nlos import CityModelNlos, restored_for_hdop

    frame = EnuFrame.at_geodetic(np.deg2rad(22.2990), np.deg2rad(114.1780), 1.0)
    fps = read_kml(DATA / "demo_HK_TST_fix.kml", frame)
    truth = read_trajectory(DATA / "groundTruth_TST20210517.csv")
    ant = frame.to_enu(truth.pos_ecef_m[np.isfinite(truth.pos_ecef_m).all(axis=1)])
    ant = ant[np.linspace(0, len(ant) - 1, a.epochs).astype(int)]
    rng = np.random.default_rng(0)
    city = CityModelNlos(fps)
    t_build = time.perf_counter()
    city.blocked(ant[0], np.array([[0.0, 0.0, 1.0]]))  # the scene is built on first use
    t_build = time.perf_counter() - t_build
    rows = {"robust decision (17 casts/sat) + HDOP floor": [], "one cast from the prediction": []}
    n_blocked = 0
    for p in ant:
        az, el = rng.uniform(0, 2 * np.pi, a.sats), np.arcsin(rng.uniform(np.sin(np.deg2rad(10)), 1, a.sats))
        d = np.column_stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
        t0 = time.perf_counter()
        share = city.blocked_share(p, d, 3.0)
        drop = share >= 0.8
        restored_for_hdop(drop, np.full(a.sats, "los"), share, np.zeros(a.sats), np.ones(a.sats), d,
                           np.array(["G"] * a.sats), 3.0)
        t1 = time.perf_counter()
        city.blocked(p, d)
        t2 = time.perf_counter()
        rows["robust decision (17 casts/sat) + HDOP floor"].append(t1 - t0)
        rows["one cast from the prediction"].append(t2 - t1)
        n_blocked += int(drop.sum())
    base = statistics.median(rows["one cast from the prediction"])
    print(f"TST KML: {len(fps)} buildings, scene built in {t_build * 1e3:.0f} ms; {a.epochs} epochs x {a.sats} "
          f"satellites; {n_blocked / a.epochs:.1f} model-blocked per epoch")
    print(f"{'what':48s} {'p50 ms':>8s} {'p95 ms':>8s} {'x baseline':>10s}")
    for k, v in rows.items():
        v = np.asarray(v)
        print(f"{k:48s} {np.median(v) * 1e3:8.2f} {np.percentile(v, 95) * 1e3:8.2f} {np.median(v) / base:10.1f}")


if __name__ == "__main__":
    main()
