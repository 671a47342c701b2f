"""Higher-rate, irregularly spaced RINEX 2.11 (GPS + GLONASS) end to end: read, snapshot, graph.

The file is made from a 10 Hz simulated drive by keeping epochs 0.1-0.3 s apart (a real 5 Hz
urban recording drops and delays epochs) and shifting each tag by float noise (``x.3999998``),
the pseudoranges moving with it as a receiver clock would; written as RINEX 2.11 with GLONASS
records the project has no ephemerides for. Before the epoch grid, five epochs of a second
shared one graph time and the IMU/motion preintegration died on ``dt <= 0``.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml

from pgnss_graph.evaluation.metrics import evaluate
from pgnss_graph.evaluation.trajectory_io import read_trajectory
from pgnss_graph.gnss.rinex import read_obs
from pgnss_graph.sim.scenario import load_scenario
from pgnss_graph.sim.simulate import simulate
from tests.gnss.rinex2 import write_rinex2


@pytest.fixture(scope="module")
def high_rate(tmp_path_factory):
    d = tmp_path_factory.mktemp("high_rate")
    sc = load_scenario("short_test")
    sc.name = "high_rate"
    sc.vehicle.duration_s = 40.0
    sc.gnss.rate_hz = 10.0
    sc.lidar.enabled = False
    # light urban: GPS alone (RINEX 2.11 carries no BeiDou) must be well determined, so that
    # the test judges the time handling, not a canyon's geometry
    sc.city.layout = "open"
    sc.traffic.n_buses = sc.traffic.n_cars = 0
    simulate(sc, d / "sim")
    rng = np.random.default_rng(4)
    steps = rng.choice([1, 2, 2, 2, 2, 3], size=400)
    keep = np.cumsum(np.r_[0, steps])
    keep = keep[keep < 401]
    jitter = rng.choice([0.0, -2e-7, 1e-7, 3e-7], size=keep.size)
    write_rinex2(d / "sim" / "rover.obs", d / "rover5hz.11o", keep, jitter, interval_s=0.2)
    write_rinex2(d / "sim" / "rover.obs", d / "rover5hz_badheader.11o", keep, jitter, interval_s=1.0)
    return d, keep


def pgnss(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "pgnss_graph", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_rinex211_high_rate_file_reads_with_irregular_tags(high_rate):
    d, keep = high_rate
    obs = read_obs(d / "rover5hz.11o")
    assert obs.header.version == pytest.approx(2.11)
    assert obs.epoch_tow_s.size == keep.size
    steps = np.diff(obs.epoch_tow_s)
    assert steps.min() == pytest.approx(0.1, abs=1e-6) and steps.max() == pytest.approx(0.3, abs=1e-6)
    assert {"G", "R"} <= {s[0] for s in obs.rec_sat}


@pytest.mark.parametrize("name", ["rover5hz.11o", "rover5hz_badheader.11o"])
def test_spp_on_high_rate_rinex211(high_rate, tmp_path, name):
    d, keep = high_rate
    truth = read_trajectory(d / "sim" / "truth.csv", truth=True)
    r = pgnss("spp", d / "sim" / "rover.obs", d / "sim" / "nav.rnx", "--systems", "G", "--out", tmp_path / "ref.csv")
    assert r.returncode == 0, r.stderr
    ref = read_trajectory(tmp_path / "ref.csv")
    out = tmp_path / "wls.csv"
    r = pgnss("spp", d / name, d / "sim" / "nav.rnx", "--systems", "G", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    sol = read_trajectory(out)
    assert len(sol) == keep.size
    assert np.all(np.diff(sol.t_gps_s) > 0.05)
    # the same epochs as the 10 Hz RINEX 3 original: the same fixes (GPS only, NLOS uncorrected)
    assert sol.available.mean() == pytest.approx(ref.available[keep].mean(), abs=0.02)
    ref_keep = ref.__class__(ref.t_gps_s[keep], ref.pos_ecef_m[keep], ref.available[keep])
    a, b = evaluate(sol, truth), evaluate(ref_keep, truth)
    assert a.h_mean_m == pytest.approx(b.h_mean_m, rel=0.02)
    assert a.h_mean_m < 5.0


@pytest.mark.parametrize("name", ["rover5hz.11o", "rover5hz_badheader.11o"])
def test_graph_methods_run_on_high_rate_rinex211(high_rate, tmp_path, name):
    d, keep = high_rate
    cfg = {"name": "high_rate", "dataset": {"kind": "rinex", "rover_obs": str(d / name),
                                            "nav": [str(d / "sim" / "nav.rnx")],
                                            "truth": str(d / "sim" / "truth.csv"), "systems": "G"},
           "methods": ["wls", "fgo_batch", "fgo_fixed_lag"]}
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(cfg))
    r = pgnss("run", tmp_path / "run.yaml", "--out", tmp_path / "run", "--quiet")
    assert r.returncode == 0, r.stderr
    truth = read_trajectory(d / "sim" / "truth.csv", truth=True)
    wls = evaluate(read_trajectory(tmp_path / "run" / "trajectories" / "wls.csv"), truth)
    for m, started in (("fgo_batch", 0.99), ("fgo_fixed_lag", 0.95), ("fgo_fixed_lag_filter", 0.95)):
        est = read_trajectory(tmp_path / "run" / "trajectories" / f"{m}.csv")
        assert len(est) == keep.size and np.all(np.diff(est.t_gps_s) > 0.05), m
        assert est.available.mean() >= started, m
        # the graph beats the snapshot on the same epochs, and the header's INTERVAL is irrelevant
        st = evaluate(est, truth)
        assert st.h_mean_m < wls.h_mean_m and st.h_mean_m < 3.0, m


def test_tag_offsets_are_exact_at_sub_microsecond_level(high_rate):
    """The float tags' offsets (0.1-0.3 us, 30-90 m of pseudorange) come off exactly: the epochs
    of the RINEX 2.11 copy carry the original's pseudoranges to a centimetre. From continuous
    GPS seconds (1.4e9 s, 0.24 us resolution) they came off quantised, tens of metres wrong."""
    from pgnss_graph.gnss.rinex import read_nav
    from pgnss_graph.navigation.sources import gnss_inputs

    d, keep = high_rate
    nav = read_nav(d / "sim" / "nav.rnx")
    ref = gnss_inputs(read_obs(d / "sim" / "rover.obs"), nav, "G").events
    got = gnss_inputs(read_obs(d / "rover5hz.11o"), nav, "G").events
    assert len(got) == keep.size
    worst = 0.0
    for k, ev in zip(keep, got):
        a, b = ref[k].epoch, ev.epoch
        assert abs(a.t_s - b.t_s) < 1e-6 and list(a.sat) == list(b.sat)
        worst = max(worst, float(np.max(np.abs(a.pr_m - b.pr_m), initial=0.0)))
    assert worst < 0.02  # F14.3 rounding and the TOW's own float resolution (3e-11 s = 9 mm)


@pytest.mark.slow
def test_every_method_at_5hz_with_lidar(tmp_path):
    """The 30 s drive simulated with 5 Hz GNSS, LiDAR and IMU: every method of the main job
    completes (before, the fusion's Cholesky declared the second state indeterminate: the
    clocks enter the Doppler factors with c/dt) and the fusion beats the snapshot."""
    import pgnss_graph as pg
    from pgnss_graph.config import RunConfig

    sc = yaml.safe_load((pg.config_path("short_test.yaml")).read_text())
    sc.update(name="short_test_5hz", gnss={"rate_hz": 5.0})
    (tmp_path / "sc.yaml").write_text(yaml.safe_dump(sc))
    cfg = RunConfig.model_validate({"name": "short_5hz", "plots": False,
                                    "dataset": {"kind": "simulated", "scenario": str(tmp_path / "sc.yaml")}})
    r = pg.run(cfg, tmp_path / "run")
    assert r.complete, r.errors
    st = r.stats
    assert len(r.trajectories["fusion_fixed_lag"]) >= 145  # 30 s at 5 Hz
    for m in ("fusion_fixed_lag", "fusion_fixed_lag_filter", "fusion_batch", "ukf", "fgo_batch"):
        print(f"{m}: {st[m].h_mean_m:.2f} m at 5 Hz")
        assert st[m].h_mean_m < st["wls"].h_mean_m, m
