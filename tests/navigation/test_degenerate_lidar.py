"""What the navigators make of LiDAR that does not constrain every direction (issue 18): the
scan-to-model match kept to its guess along a free direction (deterministic, whatever ICP slid),
and the map's footprint orientation error in the match covariance."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from pgnss_graph.citymodel.footprints import Footprint, rectangle
from pgnss_graph.lidar.features import extract_features
from pgnss_graph.navigation.lidar import LidarEpoch
from pgnss_graph.navigation.matching import CityModelMatcher, FootprintOrientation, polygon_centroid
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
