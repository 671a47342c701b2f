"""Front-end errors against the truth: odometry drift and city-model match NEES, checked on
explicit constructions."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from pgnss_graph.evaluation.fusion_metrics import match_errors, match_summary, odometry_errors, truth_body_enu
from pgnss_graph.evaluation.trajectory_io import Trajectory
from pgnss_graph.navigation.matching import PriorMatch
from pgnss_graph.frames import EnuFrame
from pgnss_graph.lidar.odometry import RelativePose


def _circle(n: int = 60, radius_m: float = 50.0):
    """Body poses on a circle, heading along the tangent: (n, 3) positions, (n, 3, 3) attitudes."""
    a = np.linspace(0, np.pi, n)
    p = np.c_[radius_m * np.cos(a), radius_m * np.sin(a), np.zeros(n)]
    R = Rotation.from_euler("z", (a + np.pi / 2)[:, None]).as_matrix()
    return p, R


def _rel(p, R, k0, k1, yaw_err_rad=0.0, t_err=np.zeros(3)):
    Ti = gtsam.Pose3(gtsam.Rot3(R[k0]), gtsam.Point3(*p[k0]))
    Tj = gtsam.Pose3(gtsam.Rot3(R[k1]), gtsam.Point3(*p[k1]))
    d = Ti.between(Tj)
    err = gtsam.Pose3(gtsam.Rot3.Yaw(yaw_err_rad), gtsam.Point3(*t_err))
    return RelativePose(k0, k1, d.compose(err), np.eye(6) * 1e-4)


def test_perfect_odometry_has_no_drift():
    p, R = _circle()
    rel = [_rel(p, R, k - 1, k) for k in range(1, len(p))]
    out = odometry_errors(rel, p, R)
    assert out["n_intervals"] == len(p) - 1 and out["n_chains"] == 1
    assert out["drift_pct_of_distance"] < 1e-6
    assert out["distance_m"] == pytest.approx(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)), abs=0.1)


def test_drift_matches_an_explicit_dead_reckoning():
    """A constant heading error per step compounds; the end point is recomputed by hand."""
    p, R = _circle()
    yaw = np.deg2rad(0.05)
    rel = [_rel(p, R, k - 1, k, yaw_err_rad=yaw, t_err=np.array([0.01, 0, 0])) for k in range(1, len(p))]
    # dead reckoning by hand with numpy only
    Rk, pk = R[0].copy(), p[0].copy()
    for r in rel:
        M = r.T_prev_curr.matrix()
        pk = pk + Rk @ M[:3, 3]
        Rk = Rk @ M[:3, :3]
    length = np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))
    want = 100 * np.linalg.norm(pk - p[-1]) / length
    out = odometry_errors(rel, p, R)
    assert out["drift_pct_of_distance"] == pytest.approx(want, abs=1e-3)  # rounded to 3 decimals
    assert want > 0.1  # the construction does drift


def test_a_gap_splits_the_chains():
    p, R = _circle()
    rel = [_rel(p, R, k - 1, k) for k in range(1, len(p)) if k != 30]
    out = odometry_errors(rel, p, R)
    assert out["n_chains"] == 2 and out["n_intervals"] == len(p) - 2


def _prior(k, p, cov, ok=True):
    return PriorMatch(k, ok, "" if ok else "fitness 0.1 < 0.35", p, cov, np.linalg.inv(cov), p, 0.9, 0.1, 0.0, 100)


def test_match_nees_against_a_loop_and_its_band():
    rng = np.random.default_rng(4)
    n = 400
    truth = rng.normal(size=(n, 3)) * 10
    priors = {}
    for k in range(n):
        A = rng.normal(size=(3, 3))
        C = A @ A.T + 0.1 * np.eye(3)
        e = np.linalg.cholesky(C) @ rng.normal(size=3)
        priors[k] = _prior(k, truth[k] + e, C, ok=(k % 10 != 0))
    me = match_errors(priors, np.arange(n, dtype=float), truth)
    loop = [float(me.err_enu_m[i] @ np.linalg.solve(me.cov_enu_m2[i], me.err_enu_m[i])) for i in range(n)]
    assert np.allclose(me.nees, loop)
    s = match_summary(me)
    assert s["n_accepted"] == 360 and s["n_evaluated"] == 360
    lo, hi = chi2.ppf([0.025, 0.975], 3 * 360) / 360
    assert s["nees_band_95"] == [round(lo, 3), round(hi, 3)]
    assert s["nees_consistent"] and abs(s["inside_95_ellipsoid"] - 0.95) < 0.04
    # the same errors against covariances 4x too small are not consistent
    for pm in priors.values():
        pm.cov_enu_m2 = pm.cov_enu_m2 / 4
    s4 = match_summary(match_errors(priors, np.arange(n, dtype=float), truth))
    assert not s4["nees_consistent"] and s4["nees_mean"] > hi


def test_truth_body_removes_the_rotated_lever_arm():
    frame = EnuFrame.at_geodetic(np.deg2rad(22.3), np.deg2rad(114.17), 5.0)
    t = np.arange(10.0)
    body = np.c_[t * 3.0, t * 0.5, np.zeros(10)]
    R = Rotation.from_euler("z", np.linspace(0, 1, 10)[:, None]).as_matrix()
    lever = np.array([0.5, 0.2, 1.5])
    ant = body + np.einsum("nij,j->ni", R, lever)
    tr = Trajectory(t, frame.to_ecef(ant), np.ones(10, bool))
    got = truth_body_enu(tr, t, frame, R, lever)
    assert np.allclose(got, body, atol=1e-6)
    # outside the truth's span: NaN rows, not extrapolation
    far = truth_body_enu(tr, np.array([100.0]), frame, R[:1], lever)
    assert np.isnan(far).all()
