"""Fault injection: each fault a drive meets, and the error growth it must stay within.

Faults are injected into the event stream (``tests/navigation/faults.py``) of a simulated drive
with ground truth; each bound follows from the physics of the fault:

=============================  ==============================================================
fault                          bound (2D error) and why
=============================  ==============================================================
GNSS outage 10 s, GNSS only    predicted by the constant-velocity model: within the distance
                               driven in the gap (a prediction cannot be farther off than
                               that), and back to the uncut error 10 s after it
GNSS outage 120 s, fusion      LiDAR odometry only (the recorded pass gives no city-model
                               match between epochs): the error at the start plus 1 % of the
                               distance driven (KISS-ICP drifts 0.5-1 %)
false pseudorange +80 m        one satellite of ~15: the robust kernels must reject it; an
                               accepted 80 m bias would move the fix by metres. Bound: the
                               window's mean within 0.3 m of the fault-free run
false pseudorange +10 m        hard to see against NLOS; undetected it moves an LS fix by about
                               10 m / sqrt(n) ~ 2.5 m. Bound: within 1 m of the fault-free run
receiver clock jump 1 ms       common to all pseudoranges: the clock absorbs it exactly, the
                               jump detector cuts the clock chain. Bound: within 0.3 m
a constellation blocked 5 s    its clock starts from priors alone: the run must complete (it
at start-up                    did not with Cholesky); GPS alone carries the start, so from
                               10 s after it: within 1 m of the fault-free run
city-model building missing    the nearest building to the route: its NLOS is no longer
                               predicted by the model (LiDAR and C/N0 still see it), its walls
                               cannot be matched. Bound: within 0.5 m in the window
LiDAR extrinsic 2 deg (yaw,    walls at ~15 m placed 15 m x sin 2 deg = 0.5 m off, odometry
pitch)                         translations turned 2 deg. A yaw error is absorbed by the
                               body heading, which only the motion observes (positions stay:
                               measured 1.08 m at 0 and 2 deg, 1.05 m at 10 deg); a pitch error
                               tilts walls and ground. Bound: whole-drive mean within 0.5 m
LiDAR dropout 10 s             the odometry across the dropout is not used (no frames), KISS-ICP
                               restarts from a map 10 s old; the GNSS carries the fusion:
                               within 1 m of the fault-free run in and after the window
=============================  ==============================================================

The quick cases (GNSS-only navigator on the 30 s drive) run by default; the fusion cases on
the built-in five-minute canyon are ``slow`` (CI runs them).
"""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np
import pytest

import pgnss_graph as pg
from pgnss_graph.evaluation.metrics import evaluate
from pgnss_graph.navigation.navigator import Navigator
from pgnss_graph.trajectory import Trajectory
from tests.navigation import faults as F


def _window(tr: Trajectory, truth: Trajectory, a_s: float, b_s: float):
    m = (tr.t_gps_s >= a_s - 0.5) & (tr.t_gps_s < b_s - 0.5)
    return evaluate(Trajectory(tr.t_gps_s[m], tr.pos_ecef_m[m], tr.available[m]), truth)


def _distance(truth: Trajectory, frame, a_s: float, b_s: float) -> float:
    m = (truth.t_gps_s >= a_s) & (truth.t_gps_s <= b_s)
    p = frame.to_enu(truth.pos_ecef_m[m])[:, :2]
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


# -- quick: the GNSS-only navigator on the 30 s drive ----------------------------------------------
@pytest.fixture(scope="module")
def short():
    ds = pg.load_dataset(pg.config_path("run_short_test.yaml"))
    t0 = ds.gnss().events[0].t_s
    events = list(ds.events(lidar=False, imu=False))

    def run(evs):
        return pg.navigator(ds, "gnss", lidar=False).run(evs).trajectory()

    return ds, t0, events, run, run(events)


def test_gnss_only_through_a_10s_outage(short):
    ds, t0, events, run, base = short
    a, b = t0 + 10.0, t0 + 20.0
    tr = run(F.gnss_outage(events, a, b))
    gap = (tr.t_gps_s >= a - 0.5) & (tr.t_gps_s < b - 0.5)
    st = _window(tr, ds.truth, a, b)
    # the constant-velocity prediction moves |v0| T, the vehicle at most the distance it drove
    last = np.nonzero(tr.t_gps_s < a - 0.5)[0][-1]
    e0 = _window(tr, ds.truth, tr.t_gps_s[last], tr.t_gps_s[last] + 1.0).h_max_m
    v0 = float(np.linalg.norm(tr.vel_enu_m_s[last, :2]))
    d = _distance(ds.truth, ds.frame, a, b)
    # ... and the covariance says so: the error inside 3 sigma of the predicted covariance
    truth_enu = ds.frame.to_enu(ds.truth.pos_ecef_m)
    j = np.searchsorted(ds.truth.t_gps_s, tr.t_gps_s[gap]).clip(0, len(ds.truth) - 1)
    err = np.linalg.norm((tr.enu_m(ds.frame)[gap] - truth_enu[j])[:, :2], axis=1)
    sig = np.sqrt(0.5 * np.trace(tr.cov_enu_m2[gap][:, :2, :2], axis1=1, axis2=2))
    after, after0 = _window(tr, ds.truth, b + 10.0, t0 + 40.0), _window(base, ds.truth, b + 10.0, t0 + 40.0)
    print(f"10 s outage: max {st.h_max_m:.1f} m (bound {e0:.1f} + {v0 * 10:.0f} + {d:.0f} m); error/sigma "
          f"max {np.max(err / sig):.2f}; 10 s after it {after.h_mean_m:.2f} m (uncut {after0.h_mean_m:.2f})")
    assert gap.sum() >= 9 and set(tr.status_words()[gap]) == {"predicted"}
    assert st.h_max_m <= e0 + v0 * (b - a) + d
    assert np.mean(err <= 3.0 * sig) >= 0.9
    assert after.h_mean_m <= after0.h_mean_m + 1.5


@pytest.mark.parametrize("bias_m, bound_m", [(80.0, 0.3), (10.0, 1.0)])
def test_gnss_only_false_pseudorange(short, bias_m, bound_m):
    ds, t0, events, run, base = short
    a, b = t0 + 8.0, t0 + 18.0
    sat = F.highest_satellite(events, a)
    tr = run(F.false_pseudorange(events, sat, a, b, bias_m))
    w, w0 = _window(tr, ds.truth, a, b), _window(base, ds.truth, a, b)
    print(f"+{bias_m:.0f} m on {sat}: {w.h_mean_m:.2f} m in the window (fault-free {w0.h_mean_m:.2f})")
    assert w.h_mean_m <= w0.h_mean_m + bound_m


def test_gnss_only_clock_jump(short):
    ds, t0, events, run, base = short
    a = t0 + 12.0
    tr = run(F.clock_jump(events, a, 1e-3))
    w, w0 = _window(tr, ds.truth, a, a + 15.0), _window(base, ds.truth, a, a + 15.0)
    print(f"1 ms clock jump: {w.h_mean_m:.2f} m after it (fault-free {w0.h_mean_m:.2f})")
    assert w.h_mean_m <= w0.h_mean_m + 0.3


def test_gnss_only_with_a_constellation_blocked_at_start_up(short):
    """No BeiDou for the first 5 s: its clock starts with nothing but priors and the chain
    (Cholesky declared that system indeterminate, which is why iSAM2 factorises by QR). The
    run completes; GPS alone carries the start, so the drive may be worse, not broken."""
    ds, t0, events, run, base = short
    tr = run(F.drop_constellation(events, "C", t0 - 1.0, t0 + 5.0))
    a, b = evaluate(tr, ds.truth), evaluate(base, ds.truth)
    w, w0 = _window(tr, ds.truth, t0 + 15.0, t0 + 40.0), _window(base, ds.truth, t0 + 15.0, t0 + 40.0)
    print(f"BeiDou blocked for 5 s at start-up: {a.h_mean_m:.2f} m over the drive (fault-free {b.h_mean_m:.2f}), "
          f"{w.h_mean_m:.2f} m from 10 s after it ({w0.h_mean_m:.2f})")
    assert a.availability == pytest.approx(b.availability, abs=0.05)
    assert w.h_mean_m <= w0.h_mean_m + 1.0


# -- slow: the fusion navigator on the built-in canyon -----------------------------------------------
@pytest.fixture(scope="module")
def canyon():
    ds = pg.load_dataset(pg.config_path("run_urban_canyon.yaml"))
    t0 = ds.gnss().events[0].t_s

    def run(events=None, nav=None, lid=None):
        lid = lid or ds.recorded_lidar()
        nav = nav or pg.navigator(ds, "fusion", lidar=lid)
        nav.run(events(lid) if callable(events) else ds.recorded_events(lid))
        return nav.trajectory(), nav.trajectory(smoothed=True)

    return ds, t0, run, run()


@pytest.mark.slow
def test_fusion_through_a_120s_outage(canyon):
    ds, t0, run, base = canyon
    a, b = t0 + 120.0, t0 + 240.0
    trs = run(lambda lid: F.gnss_outage(ds.recorded_events(lid), a, b))
    d = _distance(ds.truth, ds.frame, a, b)
    for tr, tb in zip(trs, base):
        e0 = _window(tb, ds.truth, a - 5.0, a).h_max_m
        st = _window(tr, ds.truth, a, b)
        print(f"{tr.source}: 120 s outage, {d:.0f} m driven: mean {st.h_mean_m:.2f} m, max {st.h_max_m:.2f} m "
              f"(bound {e0:.2f} + 1 % = {e0 + 0.01 * d:.2f} m); whole drive {evaluate(tr, ds.truth).h_mean_m:.2f} m")
        assert st.h_max_m <= e0 + 0.01 * d


@pytest.mark.slow
@pytest.mark.parametrize("bias_m, bound_m", [(80.0, 0.3), (10.0, 1.0)])
def test_fusion_false_pseudorange(canyon, bias_m, bound_m):
    ds, t0, run, base = canyon
    a, b = t0 + 100.0, t0 + 120.0
    sat = F.highest_satellite(list(ds.gnss().events), a)
    trs = run(lambda lid: F.false_pseudorange(ds.recorded_events(lid), sat, a, b, bias_m))
    for tr, tb in zip(trs, base):
        w, w0 = _window(tr, ds.truth, a, b), _window(tb, ds.truth, a, b)
        print(f"{tr.source}: +{bias_m:.0f} m on {sat}: {w.h_mean_m:.2f} m (fault-free {w0.h_mean_m:.2f})")
        assert w.h_mean_m <= w0.h_mean_m + bound_m


@pytest.mark.slow
def test_fusion_clock_jump(canyon):
    ds, t0, run, base = canyon
    a = t0 + 100.0
    trs = run(lambda lid: F.clock_jump(ds.recorded_events(lid), a, 1e-3))
    for tr, tb in zip(trs, base):
        w, w0 = _window(tr, ds.truth, a, a + 30.0), _window(tb, ds.truth, a, a + 30.0)
        print(f"{tr.source}: 1 ms clock jump: {w.h_mean_m:.2f} m (fault-free {w0.h_mean_m:.2f})")
        assert w.h_mean_m <= w0.h_mean_m + 0.3


@pytest.mark.slow
def test_fusion_with_a_building_missing_from_the_city_model(canyon):
    ds, t0, run, base = canyon
    a, b = t0 + 100.0, t0 + 130.0
    m = (ds.truth.t_gps_s > a) & (ds.truth.t_gps_s < b)
    route = ds.frame.to_enu(ds.truth.pos_ecef_m[m])[:, :2]
    fps = ds.footprints
    dist = [float(np.min(np.linalg.norm(f.xy_m[:, None, :] - route[None], axis=2))) for f in fps]
    drop = int(np.argmin(dist))
    lid = ds.recorded_lidar()
    nav = Navigator(pg.navigator_settings(ds, "fusion"), ds.platform(), [f for i, f in enumerate(fps) if i != drop],
                    lid, "fusion_fixed_lag")
    trs = run(nav=nav, lid=lid)
    for tr, tb in zip(trs, base):
        w, w0 = _window(tr, ds.truth, a, b), _window(tb, ds.truth, a, b)
        print(f"{tr.source}: building {drop} ({dist[drop]:.0f} m from the route) missing: {w.h_mean_m:.2f} m "
              f"(full model {w0.h_mean_m:.2f})")
        assert w.h_mean_m <= w0.h_mean_m + 0.5


@pytest.mark.slow
@pytest.mark.parametrize("axis", ["yaw", "pitch"])
def test_fusion_with_a_2deg_wrong_lidar_extrinsic(canyon, axis):
    from pgnss_graph.navigation.lidar import RecordedLidar

    ds, t0, run, base = canyon
    T = np.array(ds.data.T_body_lidar, float)
    Tw = T.copy()
    turn = gtsam.Rot3.Yaw if axis == "yaw" else gtsam.Rot3.Pitch
    Tw[:3, :3] = turn(np.deg2rad(2.0)).matrix() @ T[:3, :3]
    lid = RecordedLidar(ds.recorded_lidar().rec, Tw, ds.config.fusion.odometry)
    nav = Navigator(pg.navigator_settings(ds, "fusion"), dataclasses.replace(ds.platform(), T_body_lidar=Tw),
                    ds.footprints, lid, "fusion_fixed_lag")
    trs = run(nav=nav, lid=lid)
    for tr, tb in zip(trs, base):
        w, w0 = evaluate(tr, ds.truth), evaluate(tb, ds.truth)
        print(f"{tr.source}: extrinsic {axis} 2 deg off: {w.h_mean_m:.2f} m (right {w0.h_mean_m:.2f})")
        assert w.h_mean_m <= w0.h_mean_m + 15.0 * np.sin(np.deg2rad(2.0))


@pytest.mark.slow
def test_fusion_through_a_10s_lidar_dropout(canyon):
    """A new LiDAR pass over the frames with 10 s removed (KISS-ICP meets the gap itself)."""
    from pgnss_graph.navigation.lidar import LidarProducts, LidarRecording, LiveLidar, RecordedLidar

    ds, t0, run, base = canyon
    a, b = t0 + 100.0, t0 + 110.0
    f = ds.config.fusion
    s = pg.navigator_settings(ds, "fusion")
    live = LiveLidar(ds.data.T_body_lidar, f.odometry, LidarProducts(walls=s.lidar_nlos, scan=True), f.features)
    rec = LidarRecording.record(F.lidar_dropout(ds.data.lidar_events(), a, b), ds.gnss().t_s, live)
    lid = RecordedLidar(rec, ds.data.T_body_lidar, f.odometry)
    trs = run(lid=lid)
    for tr, tb in zip(trs, base):
        w, w0 = _window(tr, ds.truth, a, b + 20.0), _window(tb, ds.truth, a, b + 20.0)
        print(f"{tr.source}: 10 s LiDAR dropout: {w.h_mean_m:.2f} m in and after it (fault-free {w0.h_mean_m:.2f})")
        assert w.h_mean_m <= w0.h_mean_m + 1.0
