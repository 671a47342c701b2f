"""Factor-graph benchmark: fixed-lag latency, batch time against sequence length, peak memory,
and native versus Python CustomFactor cost on the same graph.

Every figure is measured in this run; ratios compare configurations measured side by side.

Usage:  .venv/bin/python benchmarks/bench_graph.py [--quick]
(--quick: 5 and 20 minutes only; the full run adds 60 minutes.)
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TST = (ROOT / ".." / "shared" / "data" / "hk-tst-20190428").resolve()


def _child(kind: str, n: int, custom: bool) -> dict:
    """Runs in a subprocess so that peak memory is that of one solve."""
    import gtsam

    from pgnss_graph.estimators import batch as batch_mod
    from pgnss_graph.estimators.batch import solve_batch
    from pgnss_graph.estimators.fixed_lag import run_fixed_lag
    from pgnss_graph.estimators.settings import GraphSettings
    from pgnss_graph.factors import pseudorange as pr_mod
    from pgnss_graph.sim.synthetic_gnss import FRAME, LEVER_ARM_M, synthetic_epochs

    if custom:  # the same pseudorange model as a Python CustomFactor
        import pgnss_graph.estimators.gnss_graph as gg

        gg.pseudorange_factor = pr_mod.custom_pseudorange_factor
    eps, truth = synthetic_epochs(n, sigma_m=2.0, seed=5)
    st = GraphSettings(marginals=False)
    t0 = time.perf_counter()
    if kind == "batch":
        est = solve_batch(eps, st, FRAME, LEVER_ARM_M, ["G", "C"])
        lat = None
    else:
        est = run_fixed_lag(eps, st, FRAME, LEVER_ARM_M, ["G", "C"])
        lat = est.latency_s
    dt = time.perf_counter() - t0
    err = np.linalg.norm(est.pos_ecef_m - truth, axis=1)
    out = {"seconds": dt, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "mean_error_m": float(err.mean()), "n_factors": est.info.get("n_factors")}
    if lat is not None:
        out["latency_p50_ms"] = float(np.median(lat) * 1e3)
        out["latency_p95_ms"] = float(np.percentile(lat, 95) * 1e3)
    del gtsam, batch_mod
    return out


def run_child(kind: str, n: int, custom: bool = False) -> dict:
    r = subprocess.run([sys.executable, __file__, "--child", kind, str(n), str(int(custom))],
                       capture_output=True, text=True, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def tst_latency() -> dict | None:
    if not TST.exists():
        return None
    from pgnss_graph.estimators.fixed_lag import run_fixed_lag
    from pgnss_graph.estimators.settings import GraphSettings
    from pgnss_graph.frames import EnuFrame
    from pgnss_graph.gnss.epochs import build_epochs
    from pgnss_graph.gnss.pipeline import snapshot_from_files

    run = snapshot_from_files(TST / "COM3_190428_124409.obs", [TST / "hksc1180.19n", TST / "hksc1180.19b"],
                              "wls", "GC")
    sol = run.solution
    st = GraphSettings()
    eps = build_epochs(run.rover_code, sol, run.nav)
    frame = EnuFrame.at(sol.pos_ecef_m[np.nonzero(sol.available)[0][0]])
    est = run_fixed_lag(eps, st, frame, np.zeros(3), sol.clock_systems)
    return {"epochs": len(eps), "p50_ms": float(np.median(est.latency_s) * 1e3),
            "p95_ms": float(np.percentile(est.latency_s, 95) * 1e3), "lag_s": st.lag_s}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--child", nargs=3)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(_child(a.child[0], int(a.child[1]), bool(int(a.child[2])))))
        return
    lat = tst_latency()
    if lat:
        print(f"fixed-lag on hk-tst-20190428 ({lat['epochs']} epochs, lag {lat['lag_s']:.0f} s): "
              f"per-epoch latency median {lat['p50_ms']:.2f} ms, p95 {lat['p95_ms']:.2f} ms")
    minutes = [5, 20] if a.quick else [5, 20, 60]
    print(f"\n{'sequence':>10s} {'batch (s)':>10s} {'ratio vs 5 min':>15s} {'peak RSS (MB)':>14s} "
          f"{'fixed-lag p95 (ms)':>19s} {'mean err (m)':>13s}")
    base = None
    for mnt in minutes:
        b = run_child("batch", 60 * mnt)
        f = run_child("fixed_lag", 60 * mnt)
        base = base or b["seconds"]
        print(f"{mnt:>7d} min {b['seconds']:10.2f} {b['seconds'] / base:15.2f} {b['rss_mb']:14.0f} "
              f"{f['latency_p95_ms']:19.2f} {b['mean_error_m']:13.2f}")
    print("\nnative vs Python CustomFactor pseudoranges (same graph, same model):")
    print(f"{'sequence':>10s} {'native (s)':>11s} {'custom (s)':>11s} {'custom/native':>14s} "
          f"{'FL native p95':>14s} {'FL custom p95':>14s}")
    for mnt in (5, 20):
        bn, bc = run_child("batch", 60 * mnt), run_child("batch", 60 * mnt, custom=True)
        fn, fc = run_child("fixed_lag", 60 * mnt), run_child("fixed_lag", 60 * mnt, custom=True)
        print(f"{mnt:>7d} min {bn['seconds']:11.2f} {bc['seconds']:11.2f} {bc['seconds'] / bn['seconds']:14.1f} "
              f"{fn['latency_p95_ms']:12.2f}ms {fc['latency_p95_ms']:12.2f}ms")


if __name__ == "__main__":
    main()
