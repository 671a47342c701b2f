"""The odometry gate (issue 18): the chi-square decision itself, and an injected 5 m odometry jump
on the short simulated drive, rejected by the factor-graph navigator and by the UKF, with the
graph's trajectory staying near the fusion without the jump and within the GNSS-only error or
its own (and leaving both without the gate)."""

from __future__ import annotations

import dataclasses

import gtsam
import numpy as np
import pytest
from scipy.stats import chi2

import pgnss_graph as pg
from pgnss_graph.evaluation.metrics import match
from pgnss_graph.navigation.odometry_gate import (DISABLED, REJECTED, UNTESTED, USED, OdometryGate,
                                                  OdometryGateSettings)

K_JUMP = 15
JUMP_M = np.array([5.0, 0.0, 0.0])  # along the body's forward axis: where odometry errs


def test_gate_threshold_is_the_chi_square_quantile_and_decides_by_it():
    g = OdometryGate(OdometryGateSettings(probability=0.99))
    assert g.threshold == pytest.approx(chi2.ppf(0.99, 2))
    C = np.diag([0.3, 0.3, 2.0]) ** 2  # each of fix and prediction: S = 2 C horizontally
    fix = (np.array([10.0, 20.0, 5.0]), C)
    near = (np.array([10.6, 20.0, 9.0]), C)  # NIS 0.36 / 0.18 = 2 (the height is not tested)
    far = (np.array([8.8, 20.0, 5.0]), C)  # NIS 1.44 / 0.18 = 8 ... at probability 0.99: 9.21
    farther = (np.array([8.2, 20.0, 5.0]), C)  # NIS 18
    assert g.test(1, 0.5, 10, fix, near).status == USED
    assert g.test(2, 0.5, 10, fix, far).status == USED
    v = g.test(3, 0.01, 10, fix, farther)
    assert v.status == REJECTED and v.nis == pytest.approx(18.0) and not v.accepted
    assert "degenerate" in v.reason and "NIS 18.0" in v.reason
    assert np.allclose(v.innovation_m, [1.8, 0.0])
    assert g.test(4, 0.5, 3, fix, farther).status == UNTESTED  # too few GNSS measurements
    assert g.test(5, 0.5, 10, None, farther).status == UNTESTED  # no fix
    # the motion model misfits the GNSS as much: the GNSS is the suspect, the odometry stays
    assert g.test(6, 0.5, 10, fix, farther, motion=far).status == USED  # 18 < 4 x 8
    assert g.test(7, 0.5, 10, fix, farther, motion=near).status == REJECTED  # 18 > 4 x 2
    # a fix too weak to tell: the odometry departs from the motion model beyond what it allows
    weak = (fix[0], np.eye(3) * 100.0)
    rel = np.eye(3) * 0.1  # odometry - motion: 2.4 m at 0.32 m sigma
    assert g.test(8, 0.5, 10, weak, farther, motion=near).status == USED  # no direct comparison
    v = g.test(9, 0.5, 10, weak, farther, motion=near, relative=rel)
    assert v.status == REJECTED and "departs from the motion model" in v.reason
    # ... unless the GNSS favours the odometry
    assert g.test(10, 0.5, 10, (farther[0], C), farther, motion=near, relative=rel).status == USED
    off = OdometryGate(OdometryGateSettings(enabled=False))
    assert off.test(1, 0.5, 10, fix, farther).status == DISABLED
    summ = g.summary()
    assert (summ["used"], summ["rejected"], summ["untested"], summ["degenerate"]) == (5, 3, 2, 1)
    assert [r["k"] for r in summ["rejections"]] == [3, 7, 9]


class JumpingLidar:
    """A recorded LiDAR whose odometry into epoch ``k`` is off by ``jump_m`` (body frame)."""

    def __init__(self, inner, k: int, jump_m: np.ndarray) -> None:
        self.inner, self.k, self.jump = inner, k, gtsam.Pose3(gtsam.Rot3(), gtsam.Point3(*jump_m))

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def relative(self, k_prev, t_prev_s, k, t_s):
        r = self.inner.relative(k_prev, t_prev_s, k, t_s)
        if r is not None and k == self.k:
            r = dataclasses.replace(r, T_prev_curr=r.T_prev_curr.compose(self.jump))
        return r


@pytest.fixture(scope="module")
def short():
    return pg.load_dataset(pg.config_path("run_short_test.yaml"))


def _settings(ds, enabled: bool):
    s = pg.navigator_settings(ds, "fusion")
    f = s.fusion.model_copy(update={"odometry_gate": OdometryGateSettings(enabled=enabled)})
    return s.model_copy(update={"fusion": f})


def _errors(tr, truth):
    m = match(tr, truth)
    return dict(zip(np.round(m.t_gps_s, 3), m.horizontal_m))


@pytest.fixture(scope="module")
def gnss_only(short):
    nav = pg.navigator(short, "gnss", lidar=False)
    nav.run(short.recorded_events(None))
    return _errors(nav.trajectory(), short.truth)


def _jumped(ds, enabled: bool):
    lid = ds.recorded_lidar()
    nav = pg.navigator(ds, "fusion", settings=_settings(ds, enabled), lidar=JumpingLidar(lid, K_JUMP, JUMP_M))
    nav.run(ds.recorded_events(lid))
    return nav


def _around_jump(errors: dict, nav_times: np.ndarray) -> np.ndarray:
    return np.array([errors[round(float(t), 3)] for t in nav_times[K_JUMP:K_JUMP + 4]])


def test_graph_rejects_an_injected_odometry_jump(short, gnss_only):
    gated, open_ = _jumped(short, True), _jumped(short, False)
    lid = short.recorded_lidar()
    clean = pg.navigator(short, "fusion", lidar=lid)
    clean.run(short.recorded_events(lid))
    v = {r.k: r.odometry_verdict for r in gated.records if r.odometry_verdict is not None}
    assert v[K_JUMP].status == REJECTED, v[K_JUMP].reason
    assert sum(x.status == REJECTED for x in v.values()) <= 2  # the clean intervals pass
    rec = {r.k: r for r in gated.records}
    assert rec[K_JUMP].odometry is None  # the offline batch does not take it either
    t = np.array([h.t_s for h in gated.history])
    e_gated = _around_jump(_errors(gated.trajectory(), short.truth), t)
    e_open = _around_jump(_errors(open_.trajectory(), short.truth), t)
    e_gnss = _around_jump(gnss_only, t)
    e_clean = _around_jump(_errors(clean.trajectory(), short.truth), t)
    print("after the jump: gated", np.round(e_gated, 2), "no gate", np.round(e_open, 2), "GNSS only",
          np.round(e_gnss, 2), "no jump", np.round(e_clean, 2))
    # within the worse of the GNSS-only error and the fusion's own without the jump: on this
    # hilly drive the matches carry a 1.1 m map error the GNSS alone does not have (0.2-0.3 m
    # with the GNSS noise scale, 0.5-0.8 m without). Plus 0.25 m: the motion model that bridges
    # the rejected interval leaves the estimate up to 0.2 m from where the odometry held the
    # clean run (with the scale 0.67-1.28 against 0.86-1.07 m; without it 1.04-1.14 against
    # 1.03-1.22 m)
    assert e_gated.max() <= max(e_gnss.max(), e_clean.max()) + 0.25
    assert np.all(e_gated <= e_clean + 0.5)  # ... and near the fusion without a jump
    assert e_open.max() > max(2.0, e_gnss.max())  # without the gate it does not hold


def test_ukf_rejects_the_same_jump(short):
    """The UKF on this 30 s drive starts at epoch 5 (its first fixes consistent with their own
    pseudoranges): the jump must leave it where it is without the jump."""
    def run(jump: bool):
        lid = short.recorded_lidar()
        u = pg.ukf(short, lidar=JumpingLidar(lid, K_JUMP, JUMP_M) if jump else lid)
        u.run(short.recorded_events(lid))
        return u

    u, clean = run(True), run(False)
    v = {r.k: r.odometry_verdict for r in u.records if r.odometry_verdict is not None}
    assert v[K_JUMP].status == REJECTED, v[K_JUMP].reason
    assert u.counts["odometry_rejected"] >= 1
    t = np.array([h.t_s for h in u.history])
    e = _around_jump(_errors(u.trajectory(), short.truth), t)
    e_clean = _around_jump(_errors(clean.trajectory(), short.truth), t)
    print("UKF after the jump", np.round(e, 2), "without it", np.round(e_clean, 2))
    assert np.all(np.isfinite(e)) and np.all(e <= e_clean + 0.5)
