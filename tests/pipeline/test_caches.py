"""The caches' keys: a simulated data set or a LiDAR pass is reused only while the code that wrote
it is unchanged (the version number alone did not say so: a LiDAR simulator fix was not seen by
data sets simulated before it)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pgnss_graph
from pgnss_graph.pipeline import dataset
from pgnss_graph.pipeline.stages import LIDAR_SOURCES
from pgnss_graph.sim.scenario import CONFIG_DIR


def _copy_package(tmp_path: Path) -> Path:
    root = Path(pgnss_graph.__file__).resolve().parent
    dst = tmp_path / "pgnss_graph"
    shutil.copytree(root, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "configs"))
    return dst


def test_the_code_digest_follows_the_named_sources_only(tmp_path, monkeypatch):
    pkg = _copy_package(tmp_path)
    monkeypatch.setattr(dataset, "__file__", str(pkg / "pipeline" / "dataset.py"))
    sim0, lid0 = dataset.code_digest(dataset.SIMULATOR_SOURCES), dataset.code_digest(LIDAR_SOURCES)
    key0 = dataset.simulation_key("name: x\n")
    assert dataset.simulation_key("name: y\n") != key0

    with open(pkg / "estimators" / "__init__.py", "a") as fh:  # an estimator: no data set changes
        fh.write("\n# an estimator's edit\n")
    assert dataset.code_digest(dataset.SIMULATOR_SOURCES) == sim0 and dataset.simulation_key("name: x\n") == key0
    assert dataset.code_digest(LIDAR_SOURCES) == lid0

    with open(pkg / "sim" / "lidar.py", "a") as fh:  # the LiDAR simulator: re-simulate
        fh.write("\n# a simulator fix\n")
    assert dataset.code_digest(dataset.SIMULATOR_SOURCES) != sim0 and dataset.simulation_key("name: x\n") != key0
    assert dataset.code_digest(LIDAR_SOURCES) == lid0

    with open(pkg / "perception" / "plane_fit.py", "a") as fh:  # the plane fit: a new LiDAR pass
        fh.write("\n# a plane-fit fix\n")
    assert dataset.code_digest(LIDAR_SOURCES) != lid0


def test_a_simulated_data_set_is_not_reused_after_the_simulator_changed(tmp_path, monkeypatch, fake_simulator):
    monkeypatch.setenv("PGNSS_CACHE_DIR", str(tmp_path / "cache"))
    calls = fake_simulator
    a = dataset.simulated_dataset(CONFIG_DIR / "short_test.yaml", lambda s, f: None)
    assert dataset.simulated_dataset(CONFIG_DIR / "short_test.yaml", lambda s, f: None) == a and len(calls) == 1
    monkeypatch.setattr(dataset, "code_digest", lambda parts: "changed")
    b = dataset.simulated_dataset(CONFIG_DIR / "short_test.yaml", lambda s, f: None)
    assert b != a and len(calls) == 2
