"""Moving vehicles: ray-box hits against explicit constructions, lane choice around the rover."""

from __future__ import annotations

import numpy as np

from pgnss_graph.sim.city import StreetGrid
from pgnss_graph.sim.scenario import Traffic
from pgnss_graph.sim.traffic import make_traffic, ray_box_hits

LO = np.array([[10.0, -1.0, 0.0]])
HI = np.array([[14.0, 1.0, 2.0]])


def test_ray_from_outside_hits_the_near_face() -> None:
    o = np.array([[0.0, 0.0, 1.0], [0.0, 0.5, 1.0]])
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(ray_box_hits(o, d, LO, HI), [10.0, 10.0])


def test_oblique_ray_distance_matches_the_plane_intersection() -> None:
    d = np.array([[3.0, 0.0, 4.0]]) / 5.0
    o = np.array([[12.0 - 3.0, 0.0, -4.0 + 0.0]])  # reaches the floor z = 0 at x = 12 after 5 m
    np.testing.assert_allclose(ray_box_hits(o, d, LO, HI), [5.0])


def test_box_behind_or_beside_or_beyond_range_is_missed() -> None:
    o = np.array([[20.0, 0.0, 1.0], [0.0, 5.0, 1.0], [0.0, 0.0, 1.0]])
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert np.all(np.isinf(ray_box_hits(o, d, LO, HI, t_max=np.array([np.inf, np.inf, 9.0]))))


def test_box_holding_the_origin_blocks_unless_skipped() -> None:
    rng = np.random.default_rng(0)
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.tile([[12.0, 0.0, 1.0]], (50, 1))
    # A signal leaving a point a vehicle covers is blocked at once ...
    np.testing.assert_array_equal(ray_box_hits(o, d, LO, HI), 0.0)
    # ... but a LiDAR inside a vehicle's box (it used to return range 0 everywhere) sees out.
    assert np.all(np.isinf(ray_box_hits(o, d, LO, HI, skip_enclosing=True)))
    # ... while a second box outside is still seen through the first.
    lo2, hi2 = np.vstack([LO, [[20.0, -1.0, 0.0]]]), np.vstack([HI, [[22.0, 1.0, 2.0]]])
    np.testing.assert_allclose(ray_box_hits(o[:1], np.array([[1.0, 0.0, 0.0]]), lo2, hi2,
                                            skip_enclosing=True), [8.0])


def test_vehicles_keep_off_the_rover_lanes() -> None:
    cfg = Traffic(n_buses=2, n_cars=6)
    grid = StreetGrid(np.array([0.0, 100.0]), np.array([12.0, 30.0]), np.array([500.0]),
                      np.array([12.0]))
    rover = {(1, 3.0), (1, -3.0), (0, 497.0), (0, 503.0)}
    v = make_traffic(cfg, grid, rover, np.random.default_rng(5))
    assert len(v) == 8
    on_ns = v.axis == 1
    assert np.all(np.abs(v.lateral_m[on_ns] - 100.0) <= 15.0)  # only the wide street is free
