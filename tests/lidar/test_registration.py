"""Pair registration (point-to-plane ICP) against a constructed transform, and bad input."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pgnss_graph.lidar.registration import PairRegistrationSettings, register_pair
from tests.lidar.scenes import cast, corner_scene


def test_recovers_a_constructed_transform():
    target = cast(corner_scene(), n_rings=32, n_cols=900).points
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("zyx", [2.0, 0.3, -0.2], degrees=True).as_matrix()
    T[:3, 3] = [0.45, -0.08, 0.02]
    # the same points seen from a sensor at T (target frame), with 5 mm of noise
    source = (target - T[:3, 3]) @ T[:3, :3]
    source += np.random.default_rng(0).normal(0, 0.005, source.shape)
    r = register_pair(source, target)
    E = np.linalg.inv(T) @ r.T_target_source
    assert np.linalg.norm(E[:3, 3]) < 0.01
    assert np.degrees(np.linalg.norm(Rotation.from_matrix(E[:3, :3]).as_rotvec())) < 0.05
    assert r.fitness > 0.9 and r.n_source > 500 and r.n_target > 500


@pytest.mark.parametrize("points, match", [
    (np.zeros((0, 3)), "source scan has 0 finite points"),
    (np.full((5000, 3), np.nan), "source scan has 0 finite points"),
    (np.ones((5000, 3)) * 200.0, "within 3-80 m"),
    (np.zeros((100, 2)), r"\(n, 3\)"),
])
def test_unusable_scans_give_clear_errors(points, match):
    target = cast(corner_scene(), n_rings=16, n_cols=360).points
    with pytest.raises(ValueError, match=match):
        register_pair(points, target)


def test_bad_initial_guess_is_refused():
    target = cast(corner_scene(), n_rings=16, n_cols=360).points
    with pytest.raises(ValueError, match="initial"):
        register_pair(target, target, initial=np.full((4, 4), np.nan))
    with pytest.raises(ValueError):
        PairRegistrationSettings(voxel_size_m=0.0)
