"""Sweep benchmark: the same small sweep on a LocalCluster of 1 worker and of 2 workers.

The sweep: the short canyon drive (30 s, LiDAR on) on SEEDS seeds x the methods wls,
fgo_fixed_lag and fgo_batch, one cell per (seed, method). Its data sets are simulated, and their
LiDAR passes recorded, *before* any timing (both cached in ~/.cache/pgnss_graph; they are the
same for both runs), so the timed runs do only the cells' work. Each timed run starts its own
LocalCluster into a fresh folder, and its wall time includes the cluster's start and stop (a
second or two, the same for both).

    speed-up = wall(1 worker) / wall(2 workers)      (target >= 1.6 on 2 free cores)

The first timed run of a process pays for cold caches (the data sets read from disk, the
workers' first imports): measured 2.40x in the order 1 then 2 workers, 1.56x in the order 2
then 1, on the same cells. ``--repeat R`` runs the worker counts R times, alternating the order,
and the speed-up is the ratio of the median wall times.

Usage:  .venv/bin/python benchmarks/bench_sweep.py [--seeds N] [--first-seed K] [--workers 1 2] [--methods M ...]
                                                   [--repeat R]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

METHODS = ["wls", "fgo_fixed_lag", "fgo_batch"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--first-seed", type=int, default=31)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=1, help="runs of each worker count, alternating the order")
    ap.add_argument("--methods", nargs="+", default=METHODS, help="heavier ones (fusion_batch, ukf) make "
                    "the cells' work larger against the cluster's fixed costs")
    args = ap.parse_args()

    from pgnss_graph.sweep import SweepSpec, expand_cells, read_table, run_sweep
    from pgnss_graph.sweep.runner import prepare_dataset
    from pgnss_graph.sim.scenario import CONFIG_DIR

    spec = SweepSpec(name="bench", scenarios=[CONFIG_DIR / "run_short_test.yaml"],
                     seeds=list(range(args.first_seed, args.first_seed + args.seeds)), methods=args.methods)
    root = Path(tempfile.mkdtemp(prefix="bench_sweep-"))
    t0 = time.perf_counter()
    prepared = set()
    for c in expand_cells(spec, root / "prepare"):
        if c.scenario_file in prepared:
            continue
        c.scenario_file.parent.mkdir(parents=True, exist_ok=True)
        c.scenario_file.write_text(c.scenario_yaml)
        prepare_dataset(c.scenario_file, c.config.model_copy(update={"methods": []}))
        prepared.add(c.scenario_file)
    t_prep = time.perf_counter() - t0
    print(f"{len(prepared)} data sets simulated + LiDAR passes recorded (or found cached) in {t_prep:.1f} s "
          "(not timed below)")

    rows = []
    order = [n for r in range(max(args.repeat, 1)) for n in (args.workers if r % 2 == 0 else args.workers[::-1])]
    for k, n in enumerate(order):
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        res = run_sweep(spec, root / f"run{k}-workers{n}", workers=n)
        wall = time.perf_counter() - t0
        table = read_table(res.out_dir / "cells.csv")
        work = sum({r["folder"]: r["cell_s"] or 0.0 for r in table}.values())
        cpu = sum({r["folder"]: r["cell_cpu_s"] or 0.0 for r in table}.values())
        rows.append((n, wall, res.n_run, len(res.failed), work, cpu / work if work else float("nan"), load))
    import statistics

    median = {n: statistics.median(r[1] for r in rows if r[0] == n) for n in args.workers}
    base = median[args.workers[0]]
    print(f"\n{'workers':>7} {'wall s':>8} {'cells':>6} {'failed':>6} {'sum of cells s':>15} "
          f"{'cpu/wall':>9} {'speed-up':>9} {'load avg before':>16}")
    for n, wall, cells, failed, work, share, load in rows:
        print(f"{n:7d} {wall:8.1f} {cells:6d} {failed:6d} {work:15.1f} {share:9.2f} {base / wall:9.2f} {load:16.2f}")
    print("\nmedian wall: " + ", ".join(f"{n} worker(s) {m:.1f} s (speed-up {base / m:.2f}x)"
                                     for n, m in median.items()))
    print(f"\n{os.cpu_count()} cores. cpu/wall: the CPU time the cells got per second of their wall time (the "
          "cells are single-threaded: 1.0 is a core of their own; below it another job shared the cores)")


if __name__ == "__main__":
    main()
