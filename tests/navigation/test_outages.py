"""GNSS outages: every navigator carries its state across, with 'predicted' estimates (issue 12).

Real data: 60 s of epochs removed from the middle of a 5-minute slice of ``hk-tst-20190428``
(the ground-truth part): the GNSS-only navigator and the batch complete, predict through the
gap and keep their error outside it within 5 % of the uncut slice. Simulated: the fusion
navigator through a 30 s outage of the built-in canyon (LiDAR odometry and city-model matches
carry it: below 3 m, ``slow``), predicted states as causal as the rest (the inputs cut inside
an outage leave the predictions before the cut unchanged).
"""

from __future__ import annotations

import numpy as np
import pytest

import pgnss_graph as pg
from pgnss_graph.config import RunConfig
from pgnss_graph.evaluation.metrics import evaluate
from pgnss_graph.navigation.events import GnssEvent
from pgnss_graph.navigation.outages import OutageBridge
from pgnss_graph.trajectory import Trajectory
from tests.conftest import data_path
from tests.navigation.cutting import _gps_s, keep_rinex_obs_epochs


def test_outage_bridge_says_when_an_epoch_is_missing():
    b = OutageBridge()
    assert not b.due(100.0, 200.0, False)  # no interval known yet
    for t in (100.0, 101.0, 102.0, 103.0):
        b.on_epoch(t)
    assert b.interval_s == 1.0
    assert not b.due(103.0, 104.0, False) and not b.due(103.0, 104.7, False)  # late is no outage
    assert b.due(103.0, 104.75, False)
    assert not b.due(104.75, 105.7, True) and b.due(104.75, 105.75, True)  # then every interval
    assert not OutageBridge(enabled=False).due(103.0, 200.0, False)
    # the next GNSS epoch after a gap: the grid between, not a state next to the epoch
    assert b.grid(103.0, 110.0, False) == [104.0, 105.0, 106.0, 107.0, 108.0, 109.0]
    assert b.grid(103.0, 104.5, False) == []
    b.on_epoch(150.0)  # the step across an outage does not move the learnt interval
    assert b.interval_s == 1.0
    # an event on the grid waits for the epoch that may come with its stamp; just after, it is due
    assert b.times(150.0, 152.0, False, gnss=False) == []
    assert b.times(150.0, 152.01, False, gnss=False) == [152.01]
    assert b.times(150.0, 151.75, False, gnss=False) == [151.75]


def _sub(tr: Trajectory, mask: np.ndarray) -> Trajectory:
    return Trajectory(tr.t_gps_s[mask], tr.pos_ecef_m[mask], tr.available[mask])


@pytest.fixture(scope="module")
def tst_slices(tmp_path_factory):
    d = data_path("hk-tst-20190428")
    src = d / "COM3_190428_124409.obs"
    first = next(_gps_s(*ln[1:].split()[:6]) for ln in src.read_text().splitlines() if ln.startswith(">"))
    a, b = first + 860.0, first + 1160.0  # inside the ground truth's 485 s
    g0, g1 = first + 980.0, first + 1040.0
    root = tmp_path_factory.mktemp("outage")
    n_full, _ = keep_rinex_obs_epochs(src, root / "full.obs", lambda t: a <= t < b)
    n_cut, _ = keep_rinex_obs_epochs(src, root / "cut.obs", lambda t: a <= t < b and not g0 <= t < g1)
    assert n_full == 300 and n_cut == n_full - 60

    def config(obs):
        return RunConfig.model_validate({
            "name": obs.stem, "dataset": {"kind": "rinex", "rover_obs": str(obs),
                                         "nav": [str(d / "hksc1180.19n"), str(d / "hksc1180.19b")],
                                         "truth": str(d / "groundTruth_TST.csv"), "systems": "GC"},
            "methods": ["fgo_fixed_lag", "fgo_batch"], "plots": False})

    out = {}
    for name in ("full", "cut"):
        ds = pg.load_dataset(config(root / f"{name}.obs"))
        nav = pg.navigator(ds, "gnss").run(ds.events())
        out[name] = {"fgo_fixed_lag": nav.trajectory(smoothed=True), "fgo_fixed_lag_filter": nav.trajectory(),
                     "fgo_batch": pg.solve_batch(nav), "truth": ds.truth}
    return out, (g0, g1)


@pytest.mark.realdata
@pytest.mark.parametrize("method", ["fgo_fixed_lag", "fgo_fixed_lag_filter", "fgo_batch"])
def test_real_drive_with_a_60s_outage(tst_slices, method):
    out, (g0, g1) = tst_slices
    full, cut = out["full"][method], out["cut"][method]
    truth = out["full"]["truth"]
    # the receiver's clock makes the estimate times a few ms off the tags: half a second of margin
    gap_c = (cut.t_gps_s >= g0 - 0.5) & (cut.t_gps_s < g1 - 0.5)
    st = cut.status_words()
    assert gap_c.sum() >= 59 and set(st[gap_c]) == {"predicted"}
    assert cut.available[gap_c].all() and np.isfinite(cut.pos_ecef_m[gap_c]).all()
    assert "predicted" not in set(st[~gap_c])
    # Away from the outage the estimates are those of the uncut drive. Next to it they cannot
    # be: the states within the lag before it lose the epochs that smoothed them, and after
    # it the filter starts from a prediction 500 m off in a street where every snapshot fix is
    # 10-60 m off (measured: 20 s to come back). So: outside [gap - lag, gap + 40 s].
    lag = 20.0

    def away(tr):
        return (tr.t_gps_s < g0 - lag - 0.5) | (tr.t_gps_s >= g1 + 40.0)

    a, b = evaluate(_sub(cut, away(cut)), truth), evaluate(_sub(full, away(full)), truth)
    outside, inside = evaluate(_sub(cut, ~gap_c), truth), evaluate(_sub(cut, gap_c), truth)
    print(f"{method}: away from the gap {a.h_mean_m:.2f} m (uncut {b.h_mean_m:.2f} m); outside it "
          f"{outside.h_mean_m:.2f} m; in it {inside.h_mean_m:.1f} m")
    assert a.availability == pytest.approx(b.availability, abs=0.01)
    assert a.h_mean_m <= 1.05 * b.h_mean_m


@pytest.mark.slow
@pytest.mark.realdata
def test_whole_real_drive_with_a_60s_outage(tmp_path):
    """Issue 12's acceptance: 60 s removed mid-drive from the whole file; outside the gap the
    2D mean within 5 % of the uncut run, for the smoother, its zero-delay output and the batch."""
    d = data_path("hk-tst-20190428")
    src = d / "COM3_190428_124409.obs"
    first = next(_gps_s(*ln[1:].split()[:6]) for ln in src.read_text().splitlines() if ln.startswith(">"))
    g0, g1 = first + 1040.0, first + 1100.0
    keep_rinex_obs_epochs(src, tmp_path / "cut.obs", lambda t: not g0 <= t < g1)
    res = {}
    for name, obs in (("full", src), ("cut", tmp_path / "cut.obs")):
        cfg = RunConfig.model_validate({
            "name": name, "dataset": {"kind": "rinex", "rover_obs": str(obs),
                                      "nav": [str(d / "hksc1180.19n"), str(d / "hksc1180.19b")],
                                      "truth": str(d / "groundTruth_TST.csv"), "systems": "GC"},
            "methods": ["fgo_fixed_lag", "fgo_batch"], "plots": False})
        r = pg.run(cfg, tmp_path / name)
        assert r.complete, r.errors
        res[name] = r.trajectories
    truth = pg.load_dataset(cfg).truth
    for m in ("fgo_fixed_lag", "fgo_fixed_lag_filter", "fgo_batch"):
        cut, full = res["cut"][m], res["full"][m]
        gap_c = (cut.t_gps_s >= g0 - 0.5) & (cut.t_gps_s < g1 - 0.5)
        gap_f = (full.t_gps_s >= g0 - 0.5) & (full.t_gps_s < g1 - 0.5)
        assert gap_c.sum() >= 59 and set(cut.status_words()[gap_c]) == {"predicted"}
        a, b = evaluate(_sub(cut, ~gap_c), truth), evaluate(_sub(full, ~gap_f), truth)
        print(f"{m}: outside the gap {a.h_mean_m:.2f} m, uncut {b.h_mean_m:.2f} m ({a.h_mean_m / b.h_mean_m:.3f})")
        assert a.h_mean_m <= 1.05 * b.h_mean_m


def test_unbridged_outage_longer_than_the_window_keeps_the_smoother_alive():
    """With ``bridge_gaps`` off, the epoch after a 12 s outage joins the last one across a 5 s
    window (its keys had been marginalised: iSAM2 failed on a missing key)."""
    ds = pg.load_dataset(pg.config_path("run_short_test.yaml"))
    s = pg.navigator_settings(ds, "gnss")
    s = s.model_copy(update={"bridge_gaps": False, "graph": s.graph.model_copy(update={"lag_s": 5.0})})
    t0 = ds.gnss().events[0].t_s
    events = [e for e in ds.events(lidar=False, imu=False) if not (t0 + 10.0 <= e.t_s < t0 + 22.0)]
    nav = pg.navigator(ds, "gnss", settings=s, lidar=False).run(events)
    tr = nav.trajectory(smoothed=True)
    assert len(tr) == sum(isinstance(e, GnssEvent) for e in events)
    after = tr.t_gps_s > t0 + 22.5
    assert after.sum() >= 5 and tr.available[after].all()
    assert evaluate(_sub(tr, after), ds.truth).h_mean_m < 10.0  # GNSS only in the canyon


def test_predicted_states_are_causal():
    """Cut the events inside an outage: the predicted zero-delay states before the cut are the
    same (to 1 mm) as without the cut; the LiDAR frames that trigger them are not used by them."""
    ds = pg.load_dataset(pg.config_path("run_short_test.yaml"))
    t0 = ds.gnss().events[0].t_s
    g0, g1, t_cut = t0 + 12.0, t0 + 22.0, t0 + 17.3

    def run(cut: bool):
        lid = ds.recorded_lidar()
        ev = [e for e in ds.recorded_events(lid) if not (isinstance(e, GnssEvent) and g0 <= e.t_s < g1)]
        if cut:
            ev = [e for e in ev if e.t_s <= t_cut]
        nav = pg.navigator(ds, "fusion", lidar=lid)
        for e in ev:
            nav.push(e)
        return nav.history, nav.records

    (full, _), (cut, records) = run(False), run(True)
    pred = [h for h in cut if h.status == "predicted"]
    assert len(pred) >= 4  # from 12.75 s, one a second
    by_t = {round(h.t_s, 3): h for h in full}
    for h in cut:
        assert np.linalg.norm(by_t[round(h.t_s, 3)].antenna_ecef_m - h.antenna_ecef_m) <= 1e-3
    # each predicted state rests on the odometry of the frames before it
    assert all(r.odometry is not None for r in records if r.epoch.n == 0)


def _through_the_canyon_outage(make_nav, smoothed_too: bool) -> list[tuple[str, object]]:
    """(name, error statistics inside the gap) of the zero-delay (and with ``smoothed_too`` the
    lag-smoothed) trajectory of ``make_nav(ds, lidar)``'s navigator run through a 30 s GNSS
    outage of the built-in canyon (150-180 s)."""
    ds = pg.load_dataset(pg.config_path("run_urban_canyon.yaml"))
    lid = ds.recorded_lidar()
    t0 = ds.gnss().events[0].t_s
    g0, g1 = t0 + 150.0, t0 + 180.0
    nav = make_nav(ds, lid).run([e for e in ds.recorded_events(lid)
                                 if not (isinstance(e, GnssEvent) and g0 <= e.t_s < g1)])
    trs = (nav.trajectory(), nav.trajectory(smoothed=True)) if smoothed_too else (nav.trajectory(),)
    out = []
    for tr in trs:
        gap = (tr.t_gps_s >= g0 - 0.5) & (tr.t_gps_s < g1 - 0.5)
        assert gap.sum() >= 27 and set(tr.status_words()[gap]) == {"predicted"}
        st = evaluate(_sub(tr, gap), ds.truth)
        print(f"{tr.source}: in the 30 s outage mean {st.h_mean_m:.2f} m, max {st.h_max_m:.2f} m")
        out.append((tr.source, st))
    return out


@pytest.mark.slow
def test_fusion_through_a_30s_outage_of_the_built_in_canyon():
    res = _through_the_canyon_outage(lambda ds, lid: pg.navigator(ds, "fusion", lidar=lid), smoothed_too=True)
    assert len(res) == 2
    for _, st in res:
        assert st.h_mean_m < 3.0 and st.h_max_m < 5.0


@pytest.mark.slow
def test_ukf_through_a_30s_outage_of_the_built_in_canyon():
    """The reference UKF bridges the same outage with its IMU and odometry."""
    ((_, st),) = _through_the_canyon_outage(lambda ds, lid: pg.ukf(ds, lidar=lid), smoothed_too=False)
    assert st.h_mean_m < 3.0 and st.h_max_m < 5.0


@pytest.mark.realdata
def test_f9p_blackout_is_predicted_and_kept_apart_in_the_metrics(tmp_path):
    """hk-tst-20210517's F9P has no epoch for 130 s: the graph predicts through it, and the run's
    main figures stay those of the fixes (availability as the snapshot's, 83.5 %), the predicted
    states reported on their own."""
    from pathlib import Path

    from pgnss_graph.config import load_run_config

    data_path("hk-tst-20210517")
    cfg = load_run_config(Path(__file__).resolve().parents[2] / "configs" / "hk_tst_20210517_f9p.yaml")
    cfg = cfg.model_copy(update={"methods": ["wls", "fgo_batch"], "plots": False})
    r = pg.run(cfg, tmp_path / "run")
    m = r.metrics["methods"]
    assert m["fgo_batch"]["availability"] == pytest.approx(m["wls"]["availability"], abs=0.002)
    assert m["fgo_batch"]["predicted"]["n"] == 130
    assert m["fgo_batch"]["h_mean_m"] < m["wls"]["h_mean_m"]
    tr = r.trajectories["fgo_batch"]
    assert (tr.status_words() == "predicted").sum() == 130 and tr.available.all()
