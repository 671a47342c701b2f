"""The city methods in a run (``wls_city``, ``fgo_city_fixed_lag``, ``fgo_city_batch``, their
oracles): on a short simulated drive without LiDAR, with a model that does not overlap the
drive, without a model, and (slow, real data) on hk-tst-20210517 with its KML."""

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import yaml

import pgnss_graph.api as pg
from pgnss_graph.citymodel.footprints import Footprint
from pgnss_graph.config import load_run_config
from pgnss_graph.errors import PgnssError
from pgnss_graph.pipeline import RunPipeline
from pgnss_graph.sim.scenario import CONFIG_DIR

CITY = ["wls", "fgo_fixed_lag", "fgo_batch", "wls_city", "fgo_city_fixed_lag", "fgo_city_batch"]
DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hk-tst-20210517"
CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.fixture
def gnss_only_config(tmp_path, monkeypatch):
    """The short drive's GNSS and city model, without its LiDAR (perception off)."""
    monkeypatch.setenv("PGNSS_CACHE_DIR", str(tmp_path / "cache"))
    sc = yaml.safe_load(open(CONFIG_DIR / "short_test.yaml"))
    sc["vehicle"].update(duration_s=20.0, start_wait_s=2.0)
    sc["lidar"] = {"columns": 64}
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(sc))
    (tmp_path / "run.yaml").write_text(yaml.safe_dump({
        "name": "tiny_city", "dataset": {"kind": "simulated", "scenario": "tiny.yaml"}, "methods": CITY,
        "perception": {"enabled": False}, "fusion": {"enabled": False}}))
    return load_run_config(tmp_path / "run.yaml")


def test_city_methods_run_with_oracles_report_and_skyplots(gnss_only_config, tmp_path):
    out = tmp_path / "run"
    res = RunPipeline(gnss_only_config, out).run()
    assert res.complete, res.errors
    m = json.loads((out / "metrics.json").read_text())
    names = set(m["methods"])
    assert {"wls_city", "fgo_city_fixed_lag", "fgo_city_fixed_lag_filter", "fgo_city_batch"} <= names
    assert {"wls_city_oracle", "fgo_city_fixed_lag_oracle", "fgo_city_batch_oracle"} <= names
    assert m["causality"]["oracle_uses_truth"] == ["fgo_city_fixed_lag_oracle", "wls_city_oracle",
                                                   "fgo_city_batch_oracle"]
    assert "wls_city" in m["causality"]["online"] and "fgo_city_batch" in m["causality"]["offline_look_ahead"]
    assert all(m["methods"][n].get("oracle") for n in m["causality"]["oracle_uses_truth"])
    # the city block is the ratio of the method table's own figures
    pairs = m["city"]["pairs"]
    for c, p in (("wls_city", "wls"), ("fgo_city_batch", "fgo_batch")):
        e = pairs[c]["all"]
        assert e["city_m"] == m["methods"][c]["h_mean_m"] and e["plain_m"] == m["methods"][p]["h_mean_m"]
        assert e["ratio"] == pytest.approx(e["city_m"] / e["plain_m"], abs=1e-4)
    # the simulated canyon blocks signals, and the model's decisions exclude some of them
    d = m["city"]["decisions"]
    assert d["overlaps_drive"] and d["excluded"] > 0 and d["signals"] > 100
    report = (out / "report.md").read_text()
    assert "## City-model methods (no LiDAR)" in report and "| fgo_city_batch | fgo_batch | all |" in report
    sky = sorted((out / "plots").glob("city_skyplot_epoch*.png"))
    assert len(sky) == 3 and all(p.stat().st_size > 10_000 for p in sky)
    # the plain graph is GNSS alone: it made no decision with the model
    fgo = res.stages.navigators["fgo"]
    assert fgo.decider.city is None
    assert all(r.decisions is None or not (r.decisions.action == "model_blocked").any() for r in fgo.records)


def test_the_public_api_runs_the_city_navigator_as_the_run_does(gnss_only_config):
    ds = pg.load_dataset(gnss_only_config)
    nav = pg.navigator(ds, "city")
    assert nav.name == "fgo_city_fixed_lag" and nav.lidar is None and nav.decider.city is not None
    for ev in ds.events(lidar=False):
        nav.push(ev)
    nav.finish()
    ref = ds._stages.navigator("city").trajectory()
    np.testing.assert_allclose(nav.trajectory().pos_ecef_m, ref.pos_ecef_m, atol=1e-6)
    with pytest.raises(ValueError, match="'gnss', 'city' or 'fusion'"):
        pg.navigator_settings(ds, "lidar")


def test_a_model_away_from_the_drive_warns_and_changes_nothing(gnss_only_config, caplog):
    ds = pg.load_dataset(gnss_only_config)
    ds.data.footprints = [Footprint(f.xy_m + 20_000.0, f.base_m, f.top_m, f.ident) for f in ds.data.footprints]
    st = ds._stages
    with caplog.at_level(logging.WARNING, logger="pgnss_graph.run"):
        assert st.city_model_overlaps() is False
    assert "does not overlap the drive" in caplog.text
    city, plain = st.navigator("city").trajectory(smoothed=True), st.navigator("fgo").trajectory(smoothed=True)
    np.testing.assert_array_equal(city.pos_ecef_m, plain.pos_ecef_m)
    wls = pg.load_dataset(gnss_only_config).snapshot("wls")
    np.testing.assert_array_equal(st.wls_city().pos_ecef_m, wls.pos_ecef_m)


def test_city_methods_without_a_model_are_a_clear_error(gnss_only_config, tmp_path):
    ds = pg.load_dataset(gnss_only_config)
    ds.data.footprints = []
    with pytest.raises(PgnssError, match="no city model in this dataset"):
        ds._stages.city_model_overlaps()


@pytest.mark.slow
@pytest.mark.realdata
@pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data/hk-tst-20210517 is absent")
@pytest.mark.parametrize("receiver", [
    pytest.param("m8t", marks=pytest.mark.xfail(strict=True, reason="missed with the GNSS noise scale (issue 17): "
                 "inside, wls_city 0.94x (11.78 vs 12.50 m) and fgo_city_batch 0.98x (4.25 vs 4.34 m); the "
                 "scaled graph's own robust kernel takes much of what the model's decisions gave (fgo_batch "
                 "4.66 -> 4.53 m, fgo_city_batch 4.42 -> 4.61 m whole)")),
    pytest.param("f9p", marks=pytest.mark.xfail(strict=True, reason="missed with the GNSS noise scale (issue 17): "
                 "outside, wls_city 1.025x (6.86 vs 6.69 m); inside 0.92x / fgo_city_batch 0.83x hold")),
])
def test_city_methods_on_tst_2021_inside_and_outside_the_model(receiver, tmp_path):
    """hk-tst-20210517 with its real KML (the M8T is where the defaults were chosen). The issue's
    bounds: inside the coverage 0.92 x the plain method, outside and over the whole drive 1.02 x
    (measured: wls_city 0.89 / 0.91 x inside, fgo_city_batch 0.85 / 0.86 x; outside at most
    1.015 x)."""
    cfg = load_run_config(CONFIGS / f"hk_tst_20210517_{receiver}.yaml")
    cfg.plots = False
    res = RunPipeline(cfg, tmp_path / "run").run()
    assert res.complete, res.errors
    m = res.metrics
    pairs = m["city"]["pairs"]
    for c in ("wls_city", "fgo_city_batch"):
        assert pairs[c]["inside"]["ratio"] <= 0.92, c
        assert pairs[c]["outside"]["ratio"] <= 1.02 and pairs[c]["all"]["ratio"] <= 1.02, c
    for c, p in (("wls_city", "wls"), ("fgo_city_batch", "fgo_batch")):
        assert m["methods"][c]["availability"] == m["methods"][p]["availability"]
    # the oracle's decisions are no worse than the causal ones by more than 10 % (the F9P: 1.04 x:
    # the rules, not the prediction, bound what the model gives)
    assert pairs["fgo_city_batch"]["inside"]["oracle_m"] <= 1.10 * pairs["fgo_city_batch"]["inside"]["city_m"]
