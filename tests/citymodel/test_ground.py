"""The city model's ground surface against explicit constructions: footprints standing on a
tilted plane give that plane everywhere (streets included), a model without terrain is flat,
and the scan matcher's ground samples lie on the surface with its normals."""

import numpy as np

from pgnss_graph.citymodel.footprints import Footprint, rectangle
from pgnss_graph.citymodel.ground import GroundModel
from pgnss_graph.citymodel.scan_matching import MatchSettings, ModelCloud


def _plane(xy):
    return 3.0 + 0.06 * xy[..., 0] - 0.025 * xy[..., 1]


def _blocks(base_of):
    fps = []
    for i in range(6):
        for j in range(5):
            cx, cy = 60.0 * i, 50.0 * j
            c = np.array([cx, cy])
            fps.append(Footprint(rectangle(cx, cy, 30.0, 25.0), float(base_of(c)), float(base_of(c)) + 40.0,
                                 f"b{i}{j}"))
    return fps


def test_footprints_on_a_tilted_plane_give_the_plane():
    g = GroundModel(_blocks(_plane))
    q = np.random.default_rng(0).uniform([-20, -20], [320, 220], (500, 2))
    assert not g.flat
    assert np.max(np.abs(g.height_m(q) - _plane(q))) < 1e-3


def test_a_model_without_terrain_is_flat():
    g = GroundModel(_blocks(lambda c: 0.0))
    assert g.flat
    assert np.all(g.height_m(np.array([[5.0, 7.0], [400.0, -300.0]])) == 0.0)
    assert GroundModel([]).height_m(np.zeros((3, 2))).tolist() == [0.0, 0.0, 0.0]


def test_scan_matching_ground_follows_the_slope():
    fps = _blocks(_plane)
    cloud = ModelCloud(fps, MatchSettings(ground=True, ground_spacing_m=2.0, radius_m=10.0))
    up_facing = cloud.normals[:, 2] > 0.5  # the ground samples (walls face sideways)
    pts, nrm = cloud.points[up_facing], cloud.normals[up_facing]
    assert len(pts) > 1000
    assert np.max(np.abs(pts[:, 2] - _plane(pts[:, :2]))) < 1e-3
    up = np.array([-0.06, 0.025, 1.0]) / np.linalg.norm([-0.06, 0.025, 1.0])
    assert np.allclose(nrm, up, atol=1e-4)


def test_far_and_non_finite_points_get_a_height_not_an_error():
    """A diverged registration can put a scan thousands of kilometres away: the ground there is
    the neighbours' weighted mean base (explicit: every neighbour is equally far, so their plain
    mean), never a singular solve; NaN in, NaN out; within reach the local fit is unchanged."""
    fps = _blocks(_plane)
    g = GroundModel(fps)
    q = np.array([[8.86e6, 2.36e5], [np.nan, 0.0], [100.0, 80.0], [-1e300, 1e300]])
    h = g.height_m(q)
    bases = np.array([f.base_m for f in fps])
    near20 = np.argsort(np.linalg.norm(g.centre - q[0], axis=1))[:20]
    assert h[0] == np.float64(h[0]) and abs(h[0] - bases[near20].mean()) < 1e-3
    assert np.isnan(h[1]) and np.isfinite(h[3])
    assert abs(h[2] - _plane(q[2])) < 1e-3
    assert bases.min() <= h[3] <= bases.max()
