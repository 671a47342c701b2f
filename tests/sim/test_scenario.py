"""Scenario files: defaults, validation errors, bad output folders."""

import pytest

from pgnss_graph.errors import ConfigError, PgnssError
from pgnss_graph.sim.scenario import CONFIG_DIR, load_scenario
from pgnss_graph.sim.simulate import simulate
from tests.sim.conftest import tiny_scenario


@pytest.mark.parametrize("name", ["urban_canyon", "open_sky", "short_test"])
def test_shipped_scenarios_load(name):
    sc = load_scenario(CONFIG_DIR / f"{name}.yaml")
    assert sc.name == name


def test_default_is_the_urban_canyon():
    assert load_scenario(None).name == "urban_canyon"


@pytest.mark.parametrize("text, message", [
    ("city:\n  n_blocks_eats: 3\n", "city.n_blocks_eats: unknown key"),
    ("city:\n  height_range_m: [-5, 100]\n", "city.height_range_m"),
    ("vehicle:\n  loop_start_block: [4, 3]\n", "leaves the city grid"),
    ("lidar:\n  rate_hz: 0\n", "lidar.rate_hz"),
    ("gnss:\n  systems: GR\n", "GPS (G) and BeiDou (C)"),
    ("city:\n  layout: geojson\n  footprints_file: x.geojson\n", "needs vehicle.waypoints_enu_m"),
    ("- just\n- a list\n", "mapping of sections"),
    ("city: [unclosed\n", "not valid YAML"),
    ("", "the scenario file is empty"),
    ("extrinsics:\n  antenna_lever_arm_m: [0, 0, 1450]\n", "extrinsics.antenna_lever_arm_m: a lever arm"),
    ("extrinsics:\n  lidar_rpy_deg: [0, .inf, 0]\n", "extrinsics.lidar_rpy_deg.1"),
    ("vehicle:\n  duration_s: .inf\n", "vehicle.duration_s: Input should be a finite number"),
])
def test_bad_scenarios_name_the_problem(tmp_path, text, message):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match="bad.yaml") as exc:
        load_scenario(p)
    assert message in str(exc.value)


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ConfigError, match="scenario file not found"):
        load_scenario(tmp_path / "nope.yaml")


def test_refuses_a_non_empty_output_folder(tmp_path):
    out = tmp_path / "full"
    out.mkdir()
    (out / "something").write_text("x")
    with pytest.raises(PgnssError, match="exists and is not empty"):
        simulate(tiny_scenario(), out)
    assert (out / "something").exists()


def test_failure_leaves_nothing_half_written(tmp_path, monkeypatch):
    import pgnss_graph.sim.simulate as simmod

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(simmod, "_write_frames", boom)
    out = tmp_path / "ds"
    with pytest.raises(RuntimeError):
        simulate(tiny_scenario(duration_s=2.0, columns=64), out)
    assert not out.exists()
    assert not any(p.name.startswith(".ds.partial") for p in tmp_path.iterdir())
