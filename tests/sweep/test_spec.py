"""Sweep files: the cells they expand to, scenario fields set through ``scenario.*``, and clean
errors naming the file and the key."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from pgnss_graph.errors import ConfigError
from pgnss_graph.evaluation.sweep_stats import parse_side
from pgnss_graph.methods import trajectories_of
from pgnss_graph.sim.scenario import load_scenario
from pgnss_graph.sweep import expand_cells, load_sweep

BASE = {"scenarios": ["run_short_test.yaml"], "seeds": [1, 2], "methods": ["wls", "fgo_batch"]}


def sweep_file(tmp_path, **changes):
    data = {**BASE, **changes}
    data = {k: v for k, v in data.items() if v is not None}
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_cells_are_the_product_and_scenario_fields_reach_the_scenario(tmp_path):
    p = sweep_file(tmp_path, overrides={"graph.lag_s": [5, 10], "scenario.vehicle.duration_s": [12.0]},
                   fixed={"scenario.traffic.n_buses": 0})
    spec, _ = load_sweep(p)
    cells = expand_cells(spec, tmp_path / "out")
    assert len(cells) == 1 * 2 * 2 * 2  # scenarios x seeds x variants x methods
    assert {c.variant for c in cells} == {"graph.lag_s=5 scenario.vehicle.duration_s=12.0",
                                          "graph.lag_s=10 scenario.vehicle.duration_s=12.0"}
    c = next(c for c in cells if c.seed == 2 and c.method == "fgo_batch" and "lag_s=5 " in c.variant)
    assert c.config.graph.lag_s == 5 and [m.value for m in c.config.methods] == ["fgo_batch"]
    assert c.config.plots is False  # a sweep's cells skip the per-run plots unless asked
    assert c.config.dataset.scenario == c.scenario_file
    c.scenario_file.parent.mkdir(parents=True)
    c.scenario_file.write_text(c.scenario_yaml)
    sc = load_scenario(c.scenario_file)
    assert sc.seed == 2 and sc.vehicle.duration_s == 12.0 and sc.traffic.n_buses == 0
    assert sc.city.n_blocks_east == 3  # the rest is the run's own scenario (short_test.yaml)
    # one data set per seed, shared by the variants and methods on it
    assert len({c.scenario_file for c in cells}) == 2
    assert len({c.folder for c in cells}) == len(cells) and len({c.key for c in cells}) == len(cells)


def test_a_cell_key_changes_with_its_settings_only(tmp_path):
    spec, _ = load_sweep(sweep_file(tmp_path))
    a = {c.label: c.key for c in expand_cells(spec, tmp_path / "out")}
    assert a == {c.label: c.key for c in expand_cells(spec, tmp_path / "elsewhere")}  # a moved folder
    spec.fixed["graph.batch_passes"] = 0
    b = {c.label: c.key for c in expand_cells(spec, tmp_path / "out")}
    assert set(a) == set(b) and all(a[k] != b[k] for k in a)


def test_without_seeds_the_scenario_file_keeps_its_own(tmp_path):
    spec, _ = load_sweep(sweep_file(tmp_path, seeds=None))
    cells = expand_cells(spec, tmp_path / "out")
    assert {c.seed for c in cells} == {3}  # short_test.yaml's seed


@pytest.mark.parametrize("changes, message", [
    ({"seedz": [1]}, "seedz: unknown key"),
    ({"methods": ["kalman"]}, "methods.0: Input should be"),
    ({"seeds": [1, 1]}, "seeds repeat"),
    ({"overrides": {"graph.lagg_s": [5]}}, "graph.lagg_s: unknown key"),
    ({"overrides": {"graph.lag_s": [-5]}}, "graph.lag_s: Input should be greater than 0"),
    ({"overrides": {"graph.lag_s": []}}, "an empty list of values"),
    ({"overrides": {"scenario.vehicle.duration_s": [-1]}}, "vehicle.duration_s: Input should be greater"),
    ({"fixed": {"scenario.vehicl.speed": 3}}, "vehicl: unknown key"),
    ({"fixed": {"graph.lag_s.x": 3}}, "graph.lag_s is a value, not a section"),
    ({"fixed": {"methods": ["wls"]}}, "methods is the sweep's own list"),
    ({"scenarios": ["nowhere.yaml"]}, "run configuration not found: nowhere.yaml"),
    ({"scenarios": []}, "scenarios: List should have at least 1 item"),
    ({"overrides": {"graph.lag_s": [5, 10]}, "pairings": [["wls [graph.lag_s=7]", "wls [graph.lag_s=5]"]]},
     "no variant 'graph.lag_s=7'"),
])
def test_a_bad_sweep_file_names_the_file_and_the_key(tmp_path, changes, message):
    p = sweep_file(tmp_path, **changes)
    with pytest.raises(ConfigError) as e:
        spec, where = load_sweep(p)
        expand_cells(spec, tmp_path / "out", str(where))
    assert str(p) in str(e.value) and message in str(e.value), str(e.value)


def test_the_command_reports_a_bad_file_in_one_line(tmp_path):
    p = sweep_file(tmp_path, overrides={"graph.lagg_s": [5]})
    r = subprocess.run([sys.executable, "-m", "pgnss_graph", "sweep", str(p), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [f"error: {p}: graph.lagg_s=5: graph.lagg_s: unknown key"]
    assert not (tmp_path / "o").exists()  # nothing written
    r = subprocess.run([sys.executable, "-m", "pgnss_graph", "sweep", str(tmp_path / "missing.yaml")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "missing.yaml: sweep file not found" in r.stderr


def test_the_shipped_sweeps_expand(tmp_path):
    for name in ("sweep_seeds", "sweep_lag", "sweep_like_for_like", "sweep_dd_covariance"):
        spec, where = load_sweep(name)
        cells = expand_cells(spec, tmp_path / name, str(where))
        assert len({c.seed for c in cells}) >= 8 and spec.pairings
        traj = {t for m in spec.methods for t in trajectories_of(m)}
        names = [parse_side(x)[0] for pair in spec.pairings for x in pair]
        assert all(n in traj for n in names), spec.pairings


def test_the_family_sweep_is_the_seven_members_on_their_own_seeds(tmp_path):
    from pgnss_graph.sim.scenario import CONFIG_DIR

    spec, where = load_sweep("sweep_family")
    cells = expand_cells(spec, tmp_path / "family", str(where))
    members = sorted(p.stem for p in CONFIG_DIR.glob("run_family_*.yaml"))
    assert sorted({c.scenario for c in cells}) == members and len(members) == 7
    assert len(cells) == 7 * len(spec.methods) and spec.pool_scenarios
    for c in cells:  # each member's own seed, not one seed for all
        own = load_scenario(CONFIG_DIR / f"{c.scenario.removeprefix('run_')}.yaml").seed
        assert yaml.safe_load(c.scenario_yaml)["seed"] == own
    traj = {t for m in spec.methods for t in trajectories_of(m)}
    assert all(parse_side(x)[0] in traj for pair in spec.pairings for x in pair)


def test_a_pairing_no_method_writes_is_refused(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("name: s\nscenarios: [run_short_test.yaml]\nseeds: [1]\nmethods: [wls, ukf]\n"
                 "pairings: [[ukf_smoothed, wls], [fusion_batch, ukf]]\n")
    spec, where = load_sweep(p)
    with pytest.raises(ConfigError, match="'fusion_batch': no method of the sweep writes"):
        expand_cells(spec, tmp_path / "o", str(where))
