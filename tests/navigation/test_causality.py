"""Online means causal: cut every input file at a time T and the zero-delay estimates before T
must not move (issue 11).

The simulated 30 s drive is given to ``pgnss run`` as a ``rinex`` data set, as a user's own
files would be: rover and base RINEX, RINEX navigation, the ROS2 bag (LiDAR + IMU) and the city
model. The cut copy stops at T = 60 % of the drive (``tests/navigation/cutting.py``: epochs and
bag messages stamped after T removed, navigation messages transmitted after T removed). The
online methods (``fgo_fixed_lag_filter``, ``fusion_fixed_lag_filter``, ``ukf``) must give the
same estimates and the same NLOS decisions before T, to 1 mm; so must the lag-smoothed estimates
of states that left the window before T. The offline batch, which looks ahead, must differ:
that shows the cut removed information an estimator could have used. The full check runs two
``pgnss run`` passes with a live LiDAR pass each (a few minutes: ``slow``, CI runs it); the
GNSS-only navigator's check is quick and runs by default.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import pgnss_graph as pg
from pgnss_graph.config import Method, RunConfig
from tests.navigation.cutting import copy, cut_bag, cut_rinex_nav, cut_rinex_obs

ONLINE = ("fgo_fixed_lag_filter", "fusion_fixed_lag_filter", "ukf")


def _rinex_config(d, name: str, methods: list[str]) -> RunConfig:
    fr = yaml.safe_load((d / "frames.yaml").read_text())
    o = fr["enu_origin"]
    ext = fr["T_body_lidar"]
    return RunConfig.model_validate({
        "name": name, "methods": methods,
        "dataset": {"kind": "rinex", "rover_obs": str(d / "rover.obs"), "nav": [str(d / "nav.rnx")],
                    "base_obs": str(d / "base.obs"), "base_pos_ecef_m": fr["base_antenna_ecef_m"],
                    "systems": "GC", "lever_arm_m": fr["antenna_lever_arm_body_m"],
                    "lidar": str(d / "sensors"), "city_model": str(d / "city.geojson"),
                    "enu_origin": [o["lat_deg"], o["lon_deg"], o["height_m"]],
                    "T_body_lidar": {"translation_m": ext["translation_m"],
                                     "rotation_rpy_deg": ext["rotation_rpy_deg"]}},
        "graph": {"lag_s": 5.0},  # short, so that states leave the window before the cut
        "plots": False})


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """The short drive's files, and a copy cut at 60 % of it."""
    src = pg.load_dataset(pg.config_path("run_short_test.yaml")).data.sim_dir
    root = tmp_path_factory.mktemp("cut")
    full, cut = root / "full", root / "cut"
    for d in (full, cut):
        d.mkdir()
    for f in ("rover.obs", "base.obs", "nav.rnx", "city.geojson", "frames.yaml"):
        copy(src / f, full / f)
    import shutil

    shutil.copytree(src / "sensors", full / "sensors")
    rover = pg.load_dataset(_rinex_config(full, "probe", ["wls"])).gnss()
    t = rover.t_s
    t_cut = float(t[0] + 0.6 * (t[-1] - t[0])) + 0.5  # between two epochs
    n_ep = cut_rinex_obs(full / "rover.obs", cut / "rover.obs", t_cut)
    cut_rinex_obs(full / "base.obs", cut / "base.obs", t_cut)
    cut_rinex_nav(full / "nav.rnx", cut / "nav.rnx", t_cut)
    n_msg = cut_bag(full / "sensors", cut / "sensors", t_cut)
    for f in ("city.geojson", "frames.yaml"):
        copy(full / f, cut / f)
    assert 0 < n_ep < t.size and n_msg > 0
    return full, cut, t_cut


def _gnss_only(cfg: RunConfig) -> RunConfig:
    ds = cfg.dataset.model_copy(update={"lidar": None, "city_model": None, "T_body_lidar": None})
    return cfg.model_copy(update={"dataset": ds, "methods": [Method.FGO_FIXED_LAG]})


def test_gnss_navigator_is_causal(drive, tmp_path):
    """The quick check (default suite): the GNSS-only navigator on the same cut files."""
    full, cut, t_cut = drive
    a = pg.run(_gnss_only(_rinex_config(full, "full", [])), tmp_path / "full")
    b = pg.run(_gnss_only(_rinex_config(cut, "cut", [])), tmp_path / "cut")
    ta, tb = a.trajectories["fgo_fixed_lag_filter"], b.trajectories["fgo_fixed_lag_filter"]
    ia, ib = _before(ta, t_cut), _before(tb, t_cut)
    i, j = [ia[t] for t in ib], [ib[t] for t in ib]
    assert len(ib) >= 10
    assert np.abs(ta.pos_ecef_m[i] - tb.pos_ecef_m[j]).max() <= 1e-3


@pytest.fixture(scope="module")
def runs(drive, tmp_path_factory):
    full, cut, t_cut = drive
    methods = ["fgo_fixed_lag", "fusion_fixed_lag", "ukf", "fgo_batch"]
    out = tmp_path_factory.mktemp("runs")
    a = pg.run(_rinex_config(full, "full", methods), out / "full")
    b = pg.run(_rinex_config(cut, "cut", methods), out / "cut")
    assert a.complete and b.complete, (a.errors, b.errors)
    return a, b, t_cut


def _before(tr, t_cut: float):
    return {round(float(t), 3): i for i, t in enumerate(tr.t_gps_s) if t < t_cut - 0.01}


@pytest.mark.slow
@pytest.mark.parametrize("name", ONLINE)
def test_zero_delay_estimates_before_the_cut_do_not_move(runs, name):
    a, b, t_cut = runs
    ta, tb = a.trajectories[name], b.trajectories[name]
    ia, ib = _before(ta, t_cut), _before(tb, t_cut)
    assert len(ib) >= 10 and set(ib) <= set(ia)
    i, j = [ia[t] for t in ib], [ib[t] for t in ib]
    assert np.array_equal(ta.available[i], tb.available[j])
    ok = ta.available[i]
    d = np.linalg.norm(ta.pos_ecef_m[i][ok] - tb.pos_ecef_m[j][ok], axis=1)
    print(f"{name}: {len(ib)} epochs before the cut, largest difference {d.max() * 1e3:.4f} mm")
    assert d.max() <= 1e-3
    assert len(tb) < len(ta)  # the cut run ends earlier


@pytest.mark.slow
def test_nlos_decisions_before_the_cut_are_the_same(runs):
    a, b, t_cut = runs
    for kind in ("fgo", "fusion"):
        ra = {round(r.epoch.t_s, 3): r for r in a.stages.navigators[kind].records}
        rb = {round(r.epoch.t_s, 3): r for r in b.stages.navigators[kind].records if r.epoch.t_s < t_cut}
        assert len(rb) >= 10
        for t, r in rb.items():
            da, db = ra[t].decisions, r.decisions
            assert (da is None) == (db is None)
            if da is not None:
                assert np.array_equal(da.action, db.action), (kind, t)
                assert np.allclose(da.excess_m, db.excess_m, atol=1e-6)


@pytest.mark.slow
def test_smoothed_states_that_left_the_window_before_the_cut_do_not_move(runs):
    a, b, t_cut = runs
    lag = a.stages.cfg.graph.lag_s
    ta, tb = a.trajectories["fgo_fixed_lag"], b.trajectories["fgo_fixed_lag"]
    ia, ib = _before(ta, t_cut - lag - 1.0), _before(tb, t_cut - lag - 1.0)
    assert len(ib) >= 5
    i, j = [ia[t] for t in ib], [ib[t] for t in ib]
    assert np.abs(ta.pos_ecef_m[i] - tb.pos_ecef_m[j]).max() <= 1e-3


@pytest.mark.slow
def test_the_offline_batch_does_look_ahead(runs):
    """The cut removes information: the batch, which uses it, moves before T."""
    a, b, t_cut = runs
    ta, tb = a.trajectories["fgo_batch"], b.trajectories["fgo_batch"]
    ia, ib = _before(ta, t_cut), _before(tb, t_cut)
    i, j = [ia[t] for t in ib], [ib[t] for t in ib]
    assert np.linalg.norm(ta.pos_ecef_m[i] - tb.pos_ecef_m[j], axis=1).max() > 0.01


def test_city_model_methods_are_causal(drive, tmp_path):
    """The city methods (issue 13; GNSS and the city model, no LiDAR) on the cut files: the
    zero-delay graph, ``wls_city`` and the navigator's decisions (and its running C/N0 level)
    before T do not move."""
    full, cut, t_cut = drive

    def city_only(cfg: RunConfig) -> RunConfig:
        ds = cfg.dataset.model_copy(update={"lidar": None, "T_body_lidar": None})
        return cfg.model_copy(update={"dataset": ds, "methods": [Method.FGO_CITY_FIXED_LAG, Method.WLS_CITY]})

    a = pg.run(city_only(_rinex_config(full, "full", [])), tmp_path / "full")
    b = pg.run(city_only(_rinex_config(cut, "cut", [])), tmp_path / "cut")
    assert a.complete and b.complete, (a.errors, b.errors)
    for name in ("fgo_city_fixed_lag_filter", "wls_city"):
        ta, tb = a.trajectories[name], b.trajectories[name]
        ia, ib = _before(ta, t_cut), _before(tb, t_cut)
        assert len(ib) >= 10 and set(ib) <= set(ia)
        i, j = [ia[t] for t in ib], [ib[t] for t in ib]
        ok = ta.available[i]
        assert np.array_equal(ok, tb.available[j])
        assert np.abs(ta.pos_ecef_m[i][ok] - tb.pos_ecef_m[j][ok]).max() <= 1e-3, name
    ra = {round(r.epoch.t_s, 3): r for r in a.stages.navigators["city"].records}
    rb = [r for r in b.stages.navigators["city"].records if r.epoch.t_s < t_cut]
    assert len(rb) >= 10
    assert sum(int(np.sum(r.decisions.model_blocked)) for r in rb if r.decisions is not None) > 0
    for r in rb:
        da, db = ra[round(r.epoch.t_s, 3)].decisions, r.decisions
        assert (da is None) == (db is None)
        if da is not None:
            assert np.array_equal(da.action, db.action)
