"""GNSS front-end benchmark: reading, satellite states, snapshot solving, whole `pgnss spp`.

Baselines are measured in the same run: RTKLIB (its C reader ``readrnx``, ``eph2pos`` /
``satposs``-equivalent, and ``pntpos``) through ``pyrtklib``; the whole-process time is compared
with RTKLIB's own single-point run on the same file (0.24 s, DESIGN section 13).

Usage:  .venv/bin/python benchmarks/bench_gnss.py [--repeat N]
Needs ../shared/data/hk-tst-20190428 and pyrtklib (the ``test`` extra).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = (ROOT / ".." / "shared" / "data" / "hk-tst-20190428").resolve()
OBS = DATA / "COM3_190428_124409.obs"
NAVS = [DATA / "hksc1180.19n", DATA / "hksc1180.19b"]
RTKLIB_SPP_PROCESS_S = 0.24  # DESIGN section 13: RTKLIB's own SPP on this file, whole process


def timed(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def rtklib_read_and_spp():
    import pyrtklib as p

    obs, nav, sta = p.obs_t(), p.nav_t(), p.sta_t()
    t0 = time.perf_counter()
    for f in [OBS, *NAVS]:
        p.readrnx(str(f), 1, "", obs, nav, sta)
    p.sortobs(obs)
    p.uniqnav(nav)
    t_read = time.perf_counter() - t0
    opt = p.prcopt_default
    opt.navsys = p.SYS_GPS | p.SYS_CMP
    opt.ionoopt, opt.tropopt = 1, 1
    sol, azel, ssat, msg = p.sol_t(), p.Arr1Ddouble(128), p.Arr1Dssat_t(p.MAXSAT), p.Arr1Dchar(128)
    t0 = time.perf_counter()
    i, n, n_sol, n_ep = 0, obs.n, 0, 0
    while i < n:
        j, t_ep = i, obs.data[i].time
        while j < n and p.timediff(obs.data[j].time, t_ep) == 0:
            j += 1
        n_sol += p.pntpos(obs.data[i], j - i, nav, opt, sol, azel, ssat[0], msg)
        n_ep += 1
        i = j
    return t_read, time.perf_counter() - t0, n_ep, n_sol


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    if not OBS.exists():
        sys.exit(f"benchmark data not found: {OBS}")
    from pgnss_graph.gnss.observables import code_observables
    from pgnss_graph.gnss.rinex import read_navs, read_obs
    from pgnss_graph.gnss.spp import SppConfig, solve_snapshot

    r = args.repeat
    t_obs, obs = timed(lambda: read_obs(OBS), r)
    t_nav, nav = timed(lambda: read_navs(NAVS), r)
    t_sat, co = timed(lambda: code_observables(obs, nav, "GC"), r)
    cfg = SppConfig()
    t_wls, sol = timed(lambda: solve_snapshot(co, cfg, nav, obs.header.approx_pos_ecef_m), r)
    t_ls, _ = timed(lambda: solve_snapshot(co, SppConfig.for_method("ls"), nav,
                                           obs.header.approx_pos_ecef_m), r)
    cmd = [str(ROOT / ".venv" / "bin" / "pgnss"), "spp", str(OBS), *map(str, NAVS), "--systems",
           "G,C", "--out", "/tmp/pgnss_bench.csv"]
    if not Path(cmd[0]).exists():
        cmd = [sys.executable, "-m", "pgnss_graph", *cmd[1:]]
    t_proc, _ = timed(lambda: subprocess.run(cmd, capture_output=True, check=True), r)

    rows = [("read obs (1760 epochs)", t_obs, None), ("read nav (G + C)", t_nav, None),
            ("satellite states, all records", t_sat, None), ("WLS + FDE, all epochs", t_wls, None),
            ("LS, all epochs", t_ls, None), ("whole `pgnss spp` process", t_proc, RTKLIB_SPP_PROCESS_S)]
    try:
        rt_read, rt_spp, n_ep, n_sol = rtklib_read_and_spp()
        rows[0] = (rows[0][0], t_obs, rt_read)
        rows[3] = (rows[3][0], t_wls, rt_spp)
        rtk_note = f"RTKLIB pntpos via pyrtklib: {n_sol}/{n_ep} epochs solved"
    except ImportError:
        rtk_note = "pyrtklib not installed: RTKLIB baselines skipped"
    n_rec, n_ep_ours = co.pr_m.size, sol.n_epochs
    print(f"{'step':34s} {'pgnss (s)':>10s} {'baseline (s)':>13s} {'ratio':>7s}")
    for name, ours, base in rows:
        b = f"{base:13.3f}" if base is not None else f"{'-':>13s}"
        ratio = f"{ours / base:7.2f}" if base else f"{'-':>7s}"
        print(f"{name:34s} {ours:10.3f} {b} {ratio}")
    print(f"per epoch: states {1e6 * t_sat / n_ep_ours:.0f} us, WLS {1e6 * t_wls / n_ep_ours:.0f} us "
          f"({n_rec} records, {n_ep_ours} epochs, availability {100 * sol.availability:.1f} %)")
    print(rtk_note + "; baseline of the whole process: RTKLIB's own SPP, 0.24 s (DESIGN 13)")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
