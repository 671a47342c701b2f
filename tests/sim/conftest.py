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


def with_physics(sc, physics: str, keep: tuple[str, ...] = ()):
    """``sc`` rebuilt as a file naming ``physics`` would be: the preset fills in its keys
    (signal model, terrain grade, AHRS heading) except those in ``keep``."""
    data = sc.model_dump(exclude={"physics"})
    preset_keys = {"gnss": "signal_model", "city": "terrain_max_grade"}
    for section, key in preset_keys.items():
        if key not in keep:
            data[section].pop(key)
    if "heading" not in keep:
        data["imu"]["ahrs"].pop("heading")
    return type(sc).model_validate({**data, "physics": physics})


@pytest.fixture(scope="session", params=["wave1", "current"])
def tiny_dataset(request, tmp_path_factory):
    """The tiny drive with each physics option set (issue 14's, the default, and wave 1's)."""
    out = tmp_path_factory.mktemp("sim") / f"tiny_{request.param}"
    sc = tiny_scenario()
    sc = with_physics(sc, request.param)
    if request.param == "current":
        assert sc.gnss.signal_model == "received_power" and sc.city.terrain_max_grade > 0
    summary = simulate(sc, out)
    return out, summary
