"""A tiny simulated data set shared by the simulator tests (built once per session)."""

from __future__ import annotations

import pytest

from pgnss_graph.sim.scenario import load_scenario
from pgnss_graph.sim.simulate import simulate


def tiny_scenario(**over):
    sc = load_scenario("short_test")
    sc.vehicle.duration_s = over.pop("duration_s", 8.0)
    sc.vehicle.start_wait_s = 2.0
    sc.lidar.columns = over.pop("columns", 512)
    for k, v in over.items():
        section, key = k.split("__")
        setattr(getattr(sc, section), key, v)
    return sc


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "tiny"
    summary = simulate(tiny_scenario(), out)
    return out, summary
