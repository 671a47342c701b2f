"""End-to-end: the README's main job on real urban data, through the installed command line."""

import json
import subprocess
import sys

import pytest

from tests.conftest import data_path


@pytest.mark.slow
@pytest.mark.realdata
def test_main_job_on_hong_kong_urban_canyon(tmp_path):
    d = data_path("hk-tst-20190428")
    out = tmp_path / "tst.csv"
    r = subprocess.run([sys.executable, "-m", "pgnss_graph", "spp", d / "COM3_190428_124409.obs",
                        d / "hksc1180.19n", d / "hksc1180.19b", "--systems", "G,C", "--out", out,
                        "--pos", tmp_path / "tst.pos"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-m", "pgnss_graph", "eval", out, d / "groundTruth_TST.csv",
                        "--out", tmp_path / "m.json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["n_epochs"] == 485 and m["availability"] >= 0.95 and m["h_mean_m"] <= 15.0
    # The .pos file agrees with the CSV.
    r = subprocess.run([sys.executable, "-m", "pgnss_graph", "eval", tmp_path / "tst.pos",
                        d / "groundTruth_TST.csv"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and f"{m['h_mean_m']:.2f}" in r.stdout
