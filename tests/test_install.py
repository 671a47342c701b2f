"""A non-editable install works: the wheel carries the built-in configurations, and ``pgnss
simulate`` / ``pgnss run`` find them from there (issue 11: they used to live outside the package).

The wheel is built without network (no build isolation) and unpacked into a folder of its own;
the test runs the commands with that folder first on the path and from a working directory
outside the repository, so nothing of the source tree can stand in for it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILT_IN = ("urban_canyon.yaml", "short_test.yaml", "run_urban_canyon.yaml", "run_short_test.yaml",
            "heldout_canyon.yaml", "run_calibration_canyon.yaml")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(tmp / "dist"), str(ROOT)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    (whl,) = list((tmp / "dist").glob("pgnss_graph-*.whl"))
    site = tmp / "site"
    with zipfile.ZipFile(whl) as z:
        names = set(z.namelist())
        z.extractall(site)
    return whl, names, site


def _run(site: Path, cwd: Path, *args: str, timeout: float = 900) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(site))
    return subprocess.run([sys.executable, "-m", "pgnss_graph", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=env)


def test_the_wheel_carries_the_built_in_configurations(installed):
    _, names, _ = installed
    for f in BUILT_IN:
        assert f"pgnss_graph/configs/{f}" in names
    assert not any(n.startswith(("tests/", "configs/", "notebooks/")) for n in names)


@pytest.mark.slow
def test_simulate_and_run_from_the_wheel(installed, tmp_path, monkeypatch):
    _, _, site = installed
    env_cache = tmp_path / "cache"
    monkeypatch.setenv("PGNSS_CACHE_DIR", str(env_cache))
    probe = subprocess.run([sys.executable, "-c", "import pgnss_graph, sys; print(pgnss_graph.__file__)"],
                           capture_output=True, text=True, cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(site)))
    assert probe.stdout.strip().startswith(str(site)), probe.stdout  # the wheel's copy, not the source tree
    r = _run(site, tmp_path, "simulate", "short_test", "--out", str(tmp_path / "sim"), "-q")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "sim" / "rover.obs").exists() and (tmp_path / "sim" / "sensors").exists()
    cfg = tmp_path / "run.yaml"
    cfg.write_text("name: wheel\ndataset: {kind: simulated, scenario: short_test.yaml}\nmethods: [wls, fgo_fixed_lag]\n"
                   "plots: false\n")
    # a scenario named in a user's file resolves next to the file, else among the built-in ones
    r = _run(site, tmp_path, "run", str(cfg), "--out", str(tmp_path / "run"), "-q")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "run" / "metrics.json").exists()
