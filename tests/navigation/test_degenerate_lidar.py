"""What the navigators make of LiDAR that does not constrain every direction (issue 18): the
scan-to-model match kept to its guess along a free direction (deterministic, whatever ICP slid),
the map's footprint orientation error in the match covariance and the matches that share it,
and the prediction that takes the odometry only where its registrations constrain the motion."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from pgnss_graph.citymodel.footprints import Footprint, rectangle
from pgnss_graph.lidar.features import extract_features
from pgnss_graph.lidar.odometry import RelativePose
from pgnss_graph.navigation.lidar import LidarEpoch
from pgnss_graph.navigation.matching import CityModelMatcher, FootprintOrientation, polygon_centroid
from pgnss_graph.navigation.navigator import predict_with_odometry
from tests.citymodel.test_scan_matching import CORRIDOR, _pose, simulate_scan


def test_a_corridor_match_keeps_the_guess_along_the_corridor():
    T_true = _pose(0.0, 0.0, 1.8, 0.0)  # the LiDAR (the body frame here: no extrinsic)
    pts, ring = simulate_scan(CORRIDOR, T_true, columns=1024)
    le = LidarEpoch(0, 0.0, 0.0, scan_m=pts.astype(np.float32), features=extract_features(pts, ring))
    matcher = CityModelMatcher(CORRIDOR, np.eye(4))
    guess = gtsam.Pose3(gtsam.Rot3.Yaw(np.radians(1.0)), np.array([6.0, 0.7, 0.0]))  # height: ground level
    free = np.array([[1.0], [0.0], [0.0]])  # the corridor's axis, East
    got = [matcher.match(1, le, np.eye(4), guess, free_enu=free) for _ in range(3)]
    assert all(m.ok for m in got)
    p = np.array([m.p_body_enu_m for m in got])
    assert np.ptp(p, axis=0).max() < 1e-3  # the same every call, to a millimetre
    assert p[0, 0] == pytest.approx(6.0, abs=0.05)  # along the corridor: the guess
    assert abs(p[0, 1]) < 0.05  # across it: the walls
    assert p[0, 2] == pytest.approx(1.8, abs=0.05)  # in height: the ground


def test_footprint_orientation_error_grows_along_a_long_wall():
    """A 400 m block south of the road: beside its middle a turned footprint barely moves the
    wall there, 150 m from it the wall moves by 150 m x the angle; along the wall nothing."""
    block = [Footprint(rectangle(0.0, -10.0, 400.0, 12.0), 0.0, 30.0, "block")]
    fo = FootprintOrientation(block)
    sig = np.radians(1.0)
    mid = fo.covariance(np.array([0.0, 0.0]), 50.0, sig)
    end = fo.covariance(np.array([150.0, 0.0]), 50.0, sig)
    assert np.sqrt(mid[1, 1]) < 0.05
    assert np.sqrt(end[1, 1]) == pytest.approx(150.0 * sig, rel=0.05)
    assert end[0, 0] == pytest.approx(0.0, abs=1e-9) and end[2, 2] == 0.0
    # the wall's back side and walls out of reach add nothing; a small building little
    assert np.allclose(fo.covariance(np.array([150.0, -30.0]), 5.0, sig), 0.0)
    small = FootprintOrientation([Footprint(rectangle(0.0, -10.0, 20.0, 12.0), 0.0, 30.0, "small")])
    assert np.sqrt(np.linalg.eigvalsh(small.covariance(np.array([8.0, 0.0]), 50.0, sig)).max()) < 0.2
    assert polygon_centroid(block[0].xy_m) == pytest.approx([0.0, -10.0])


def test_matches_of_the_same_footprints_share_their_map_error():
    """Three matches of the same corridor a second apart: the map's part of the covariance is
    1, 2, 3 times its own (the walls' error is the same each time); once the window has passed,
    once again; without a window each match stands alone."""
    T_true = _pose(0.0, 0.0, 1.8, 0.0)
    pts, ring = simulate_scan(CORRIDOR, T_true, columns=1024)
    feats = extract_features(pts, ring)
    guess = gtsam.Pose3(gtsam.Rot3(), np.array([0.0, 0.3, 0.0]))

    def across(matcher, t):
        le = LidarEpoch(0, t, t, scan_m=pts.astype(np.float32), features=feats)
        m = matcher.match(1, le, np.eye(4), guess)
        assert m.ok
        return m.cov_enu_m2[1, 1]

    m = CityModelMatcher(CORRIDOR, np.eye(4), window_s=20.0)
    v = [across(m, t) for t in (0.0, 1.0, 2.0, 40.0)]
    step = v[1] - v[0]
    assert step > 0.5 and v[2] - v[1] == pytest.approx(step, rel=0.01)  # + the map's part each time
    assert v[3] == pytest.approx(v[0], rel=0.01)  # out of the window
    alone = CityModelMatcher(CORRIDOR, np.eye(4))
    assert [across(alone, t) for t in (0.0, 1.0)] == pytest.approx([v[0], v[0]], rel=0.01)
    assert m.orientation.shares(np.array([0.0, 0.0]), 50.0) == pytest.approx({0: 0.5, 1: 0.5})


def _rel(t_m, cov_trans) -> RelativePose:
    C = np.zeros((6, 6))
    C[:3, :3] = np.eye(3) * 1e-6
    C[3:, 3:] = cov_trans
    return RelativePose(0, 1, gtsam.Pose3(gtsam.Rot3.Yaw(0.1), np.asarray(t_m, float)), C, 0.0, 10)


def test_prediction_takes_the_odometry_where_it_constrains_and_the_motion_model_where_not():
    last = gtsam.Pose3(gtsam.Rot3.Yaw(np.pi / 2), np.array([100.0, 50.0, 2.0]))  # heading North
    motion = gtsam.Pose3(last.rotation(), np.array([100.0, 60.0, 2.0]))  # 10 m North
    # a corridor along the body's x (North here): KISS-ICP stood still along it, 0.5 m sideways
    corridor = _rel([0.0, 0.5, 0.0], np.diag([100.0 ** 2, 0.01, 0.01]))
    pose, P = predict_with_odometry(last, corridor, motion, 1.0 / 3.0)
    p = np.asarray(pose.translation())
    assert p[1] == pytest.approx(60.0, abs=0.01)  # along the corridor: the motion model
    assert p[0] == pytest.approx(100.0 - 0.5, abs=0.05)  # across it: the odometry (body y = West)
    assert np.sqrt(P[1, 1]) == pytest.approx(np.sqrt(1.0 / 3.0), rel=0.01) and np.sqrt(P[0, 0]) < 0.11
    assert gtsam.Rot3.Logmap(last.rotation().between(pose.rotation()))[2] == pytest.approx(0.1)
    # a well-constrained interval is the odometry's
    street = _rel([9.0, 0.2, 0.0], np.eye(3) * 0.05 ** 2)
    pose, _ = predict_with_odometry(last, street, motion, 1.0 / 3.0)
    assert np.asarray(pose.translation()) == pytest.approx(np.asarray(last.compose(street.T_prev_curr).translation()),
                                                          abs=0.1)
