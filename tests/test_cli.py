"""The command line as a user runs it: outputs, messages and exit codes."""

import subprocess
import sys

import numpy as np
import pytest

from pgnss_graph.evaluation.trajectory_io import read_trajectory
from tests.conftest import data_path


def pgnss(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "pgnss_graph", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_version():
    r = pgnss("--version")
    assert r.returncode == 0 and r.stdout.startswith("pgnss_graph ")


@pytest.mark.realdata
def test_spp_writes_csv_and_pos_and_evaluates(tmp_path):
    d = data_path("gsi-static-2005")
    out, pos = tmp_path / "sol.csv", tmp_path / "sol.pos"
    r = pgnss("spp", d / "07590920.05o", d / "07590920.05n", "--systems", "G", "--out", out,
              "--pos", pos, "--truth", "-3976219.5082,3382372.5671,3652512.9849")
    assert r.returncode == 0, r.stderr
    assert "120 epochs, 115 with a solution" in r.stdout and "H mean" in r.stdout
    assert "unavailable: 5 x GDOP above 30" in r.stdout
    lines = out.read_text().splitlines()
    assert lines[0] == "gps_week,tow_s,status,x_m,y_m,z_m,lat_deg,lon_deg,height_m,n_sat,hdop"
    assert len(lines) == 121 and sum(",fix," in ln for ln in lines[1:]) == 115
    assert all(ln.split(",")[3] == "" for ln in lines[1:] if ",unavailable," in ln)
    a, b = read_trajectory(out), read_trajectory(pos)
    assert np.allclose(a.pos_ecef_m[a.available], b.pos_ecef_m, atol=1e-3)
    r = pgnss("eval", out, "35.16117,139.61345,0", "--out", tmp_path / "e.json")
    assert r.returncode == 0 and (tmp_path / "e.json").exists()


@pytest.mark.realdata
def test_dgnss_command(tmp_path):
    d = data_path("gsi-static-2005")
    r = pgnss("spp", d / "07590920.05o", d / "07590920.05n", "--base", d / "30400920.05o",
              "--out", tmp_path / "dg.csv")
    assert r.returncode == 0, r.stderr
    assert "dgnss: 120 epochs, 115 with a solution" in r.stdout
    assert ",dgnss," in (tmp_path / "dg.csv").read_text()


@pytest.mark.parametrize("args, message", [
    (["spp", "missing.obs", "missing.nav"], "missing.obs: file not found"),
    (["spp", "{obs}", "{obs}"], "not a navigation file"),
    (["spp", "{obs}", "{nav}", "--method", "kalman"], "--method must be ls, wls or dgnss"),
    (["spp", "{obs}", "{nav}", "--systems", "X"], "unknown system letter"),
    (["spp", "{obs}", "{nav}", "--method", "dgnss"], "needs --base"),
    (["spp", "{obs}", "{nav}", "--base", "{obs}", "--base-pos", "1,2"], "not an ECEF position"),
])
def test_bad_input_gives_one_line_and_exit_code_1(tmp_path, args, message):
    d = data_path("gsi-static-2005")
    subs = {"{obs}": str(d / "07590920.05o"), "{nav}": str(d / "07590920.05n")}
    r = pgnss(*[subs.get(a, a) for a in args], cwd=tmp_path)
    assert r.returncode == 1
    assert message in r.stderr and "Traceback" not in r.stderr


@pytest.mark.realdata
def test_nav_that_does_not_cover_the_observations(tmp_path):
    obs = data_path("gsi-static-2005", "07590920.05o")
    nav = data_path("japan-static-2024", "base.nav")
    r = pgnss("spp", obs, nav, "--out", tmp_path / "x.csv")
    assert r.returncode == 1 and "no observation can be used" in r.stderr
    assert not (tmp_path / "x.csv").exists()


def test_plain_progress_prints_a_line_per_stage_and_every_ten_percent():
    import io

    from pgnss_graph.cli import PlainProgress

    out = io.StringIO()
    p = PlainProgress(out, {"gnss": "GNSS signals"})
    p("gnss", 0.0)
    for i in range(1, 101):
        p("gnss", i / 100)
    p("lidar", 0.0)
    p("lidar", 0.55)
    lines = out.getvalue().splitlines()
    assert lines[0].endswith("GNSS signals: started")
    assert sum("GNSS signals:" in ln and " %" in ln for ln in lines) == 10  # 10 %, 20 %, ... 100 %
    assert "100 %" in lines[10] and "remaining" in lines[10]
    assert lines[11].endswith("lidar: started") and "55 %" in lines[12]


def test_run_shows_stage_lines_when_its_output_goes_to_a_file(tmp_path, monkeypatch):
    """``pgnss run > log 2>&1``: plain stage lines while it runs (issue 16); ``-q`` silences them."""
    import yaml

    from pgnss_graph.sim.scenario import CONFIG_DIR

    monkeypatch.setenv("PGNSS_CACHE_DIR", str(tmp_path / "cache"))
    sc = yaml.safe_load(open(CONFIG_DIR / "short_test.yaml"))
    sc["vehicle"].update(duration_s=6.0, start_wait_s=1.0)
    sc["lidar"] = {"columns": 32}
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(sc))
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({"name": "tiny", "methods": ["wls", "fgo_fixed_lag"],
                                                       "dataset": {"kind": "simulated", "scenario": "tiny.yaml"},
                                                       "plots": False}))
    log = tmp_path / "log"
    with open(log, "w") as f:
        r = subprocess.run([sys.executable, "-m", "pgnss_graph", "run", str(tmp_path / "run.yaml"), "--out",
                            str(tmp_path / "o")], stdout=f, stderr=subprocess.STDOUT, timeout=600)
    text = log.read_text()
    assert r.returncode == 0, text
    assert "simulate: world: started" in text or "simulate:" in text
    assert "fgo_fixed_lag: started" in text and " %  elapsed" in text
    assert "Traceback" not in text
    q = subprocess.run([sys.executable, "-m", "pgnss_graph", "run", str(tmp_path / "run.yaml"), "--out",
                        str(tmp_path / "o2"), "-q"], capture_output=True, text=True, timeout=600)
    assert q.returncode == 0 and "started" not in q.stderr


def test_sweep_runs_then_resumes(tmp_path):
    from tests.sweep.test_runner import TINY

    (tmp_path / "tiny.yaml").write_text(TINY)
    out = tmp_path / "sweep"
    # a local cluster's start and 4 cells: over pgnss()'s 2 minutes on a loaded machine
    r = subprocess.run([sys.executable, "-m", "pgnss_graph", "sweep", str(tmp_path / "tiny.yaml"), "--out", str(out),
                        "--workers", "2", "-q"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    assert "4 cells: 0 finished before, 4 run, 0 failed" in r.stdout
    assert "fgo_batch" in r.stdout and "(2 seeds)" in r.stdout
    assert (out / "cells.csv").is_file() and (out / "summary.md").is_file()
    r = pgnss("sweep", tmp_path / "tiny.yaml", "--out", out, "-q")
    assert r.returncode == 0 and "4 cells: 4 finished before, 0 run, 0 failed" in r.stdout
    r = pgnss("sweep", tmp_path / "tiny.yaml", "--out", tmp_path / "tiny.yaml")
    assert r.returncode == 1 and "--out" in r.stderr and "expected a folder" in r.stderr


@pytest.mark.realdata
def test_dd_consistency_command(tmp_path):
    data_path("hk-klt-20210610")
    cfg = __import__("pathlib").Path(__file__).parents[1] / "configs" / "hk_klt_20210610.yaml"
    r = pgnss("dd-consistency", cfg, "--split", "alternate", "--out", tmp_path / "dd.md")
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "dd.md").read_text()
    assert "## calibration epochs: alternate" in text and "| herrera |" in text and "| snr |" in text
    r = pgnss("dd-consistency", cfg, "--split", "sideways")
    assert r.returncode == 1 and "unknown split 'sideways'" in r.stderr
    data_path("hk-tst-20190428")
    r = pgnss("dd-consistency", cfg.parent / "hk_tst_20190428.yaml", "--model", "snr")
    assert r.returncode == 1 and "has no base station" in r.stderr


def test_family_command_table_and_exit_codes(tmp_path):
    import json

    def member(name, fusion_batch):
        d = tmp_path / name
        d.mkdir()
        h = {"wls": 20.0, "wls_nc": 15.0, "fgo_batch": 2.0, "fgo_fixed_lag": 2.5,
             "fusion_batch": fusion_batch, "fusion_fixed_lag": 1.3, "fusion_fixed_lag_filter": 1.5,
             "ukf": 1.8}
        (d / "metrics.json").write_text(json.dumps({
            "dataset": name, "complete": True,
            "methods": {k: {"h_mean_m": v, "availability": 0.9} for k, v in h.items()},
            "nlos": {"precision": 0.9, "recall": 0.8},
            "nlos_epochs": {"wls": {"h_mean_m": 20.0, "n_epochs": 30},
                            "wls_nc": {"h_mean_m": 16.0, "n_epochs": 30}}}))
        return d

    good, bad = member("family_a", 1.0), member("family_b", 1.5)
    r = pgnss("family", good, "--out", tmp_path / "t.md")
    assert r.returncode == 0, r.stderr
    assert "| family_a |" in (tmp_path / "t.md").read_text() and "**missed**" not in r.stdout
    r = pgnss("family", good, bad)
    assert r.returncode == 1 and r.stdout.count("**missed**") == 1
    r = pgnss("family", tmp_path / "nowhere")
    assert r.returncode != 0 and "no metrics.json" in r.stderr and "Traceback" not in r.stderr
