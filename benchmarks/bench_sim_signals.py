"""Simulator benchmark: issue 14's physics (``physics: current``: received-power signals,
terrain, the AHRS filter) against the wave-1 simulator (``physics: wave1``, the baseline,
measured in the same run) on the same scenario and seed.

By default the GNSS part only (world, rover and base receivers; LiDAR and IMU off), which is what
the signal model changes most; ``--full`` simulates the whole data set (LiDAR frames dominate).

Usage:  .venv/bin/python benchmarks/bench_sim_signals.py [--scenario urban_canyon] [--full]
        (bound: the whole simulation no more than 1.5x slower than the baseline)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def _run(name: str, physics: str, full: bool) -> tuple[float, dict]:
    import csv
    from collections import Counter

    from pgnss_graph.sim.scenario import CONFIG_DIR, load_scenario
    from pgnss_graph.sim.simulate import simulate

    import yaml

    data = yaml.safe_load((CONFIG_DIR / f"{name}.yaml").read_text())
    data["physics"] = physics
    sc = type(load_scenario(CONFIG_DIR / f"{name}.yaml")).model_validate(data)
    if not full:
        sc.lidar.enabled = False
        sc.imu.enabled = False
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "ds"
        t0 = time.perf_counter()
        simulate(sc, out)
        dt = time.perf_counter() - t0
        states = Counter(r["state"] for r in csv.DictReader(open(out / "satellites.csv")))
    return dt, dict(states)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="urban_canyon")
    ap.add_argument("--full", action="store_true")
    a = ap.parse_args()
    base_s, base_states = _run(a.scenario, "wave1", a.full)
    new_s, new_states = _run(a.scenario, "current", a.full)
    part = "whole simulation" if a.full else "world + GNSS receivers"
    print(f"{a.scenario}: {part}")
    print(f"{'physics':<16} {'time s':>8} {'ratio':>6}  tracked signals by path")
    for name, t, st in (("wave1", base_s, base_states), ("current", new_s, new_states)):
        n = sum(st.values())
        shares = ", ".join(f"{k} {v / n:.1%}" for k, v in sorted(st.items(), key=lambda kv: -kv[1]))
        print(f"{name:<16} {t:8.1f} {t / base_s:6.2f}  {n}: {shares}")


if __name__ == "__main__":
    main()
