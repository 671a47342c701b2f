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


@pytest.fixture(scope="session", params=["wave1", "current"])
def tiny_dataset(request, tmp_path_factory):
    """The tiny drive with each physics option set (the default, wave1, and issue 14's)."""
    out = tmp_path_factory.mktemp("sim") / f"tiny_{request.param}"
    sc = tiny_scenario()
    if request.param == "current":
        sc = type(sc).model_validate({**sc.model_dump(exclude={"physics", "gnss", "city", "imu"}),
                                      "physics": "current",
                                      "gnss": sc.gnss.model_dump(exclude={"signal_model"}),
                                      "city": sc.city.model_dump(exclude={"terrain_max_grade"}),
                                      "imu": {**sc.imu.model_dump(exclude={"ahrs"})}})
        assert sc.gnss.signal_model == "received_power" and sc.city.terrain_max_grade > 0
    summary = simulate(sc, out)
    return out, summary
