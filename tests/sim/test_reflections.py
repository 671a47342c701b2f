"""Mirror-image reflections against an explicit path-length construction."""

import numpy as np

from pgnss_graph.citymodel.footprints import Footprint
from pgnss_graph.citymodel.mesh import extrude
from pgnss_graph.citymodel.reflection import specular_reflections as _reflections


def test_excess_path_matches_explicit_geometry():
    # One building; antenna in the street in front of its south wall (y = 10).
    fp = Footprint(np.array([[0.0, 10.0], [60.0, 10.0], [60.0, 40.0], [0.0, 40.0]]), 0.0, 50.0)
    _, walls = extrude([fp])
    a = np.array([30.0, 0.0, 2.0])
    rng = np.random.default_rng(0)
    az = rng.uniform(np.pi / 2, 3 * np.pi / 2, 200)  # satellites south of the wall (in front of it)
    el = rng.uniform(np.deg2rad(5), np.deg2rad(80), 200)
    s = np.column_stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])
    si, wi, p, excess = _reflections(a, s, walls, 200.0)
    assert si.size > 20
    R = 2.0e7  # a far satellite position along s; plane-wave limit below
    for k in range(si.size):
        sat = a + R * s[si[k]]
        direct = np.linalg.norm(sat - a)
        via = np.linalg.norm(sat - p[k]) + np.linalg.norm(p[k] - a)
        assert abs((via - direct) - excess[k]) < 1e-3
        # Specular: equal angles with the wall normal.
        n = walls.normal[wi[k]]
        u_in = (p[k] - sat) / np.linalg.norm(p[k] - sat)
        u_out = (a - p[k]) / np.linalg.norm(a - p[k])
        assert abs(np.dot(u_in, n) + np.dot(u_out, n)) < 1e-6
        # Inside the wall rectangle, and the formula 2 alpha cos(el) cos(daz).
        assert 0.0 <= p[k, 2] <= 50.0 and walls.p0[wi[k]][0] - 1e-9 <= p[k, 0]
    south = wi == np.argmin(np.abs(walls.p0[:, 1] - 10.0) + np.abs(walls.p1[:, 1] - 10.0))
    alpha = 10.0
    expect = 2 * alpha * np.cos(el[si[south]]) * np.cos(az[si[south]] - np.pi)  # normal faces south
    assert np.allclose(excess[south], np.abs(expect), atol=1e-9)


def test_no_reflection_from_behind_a_wall_or_away_from_it():
    fp = Footprint(np.array([[0.0, 10.0], [60.0, 10.0], [60.0, 40.0], [0.0, 40.0]]), 0.0, 50.0)
    _, walls = extrude([fp])
    a = np.array([30.0, 0.0, 2.0])
    # Satellite north, behind the building: the south wall faces away from it (s . n < 0), and
    # the antenna is behind the other walls.
    s_north = np.array([[0.0, np.cos(0.5), np.sin(0.5)]])
    si, _, _, _ = _reflections(a, s_north, walls, 200.0)
    assert si.size == 0
    # Satellite south (behind the antenna): the south wall mirrors it back to the antenna.
    s_south = np.array([[0.0, -np.cos(0.5), np.sin(0.5)]])
    si, wi, _, exc = _reflections(a, s_south, walls, 200.0)
    assert si.size == 1 and abs(exc[0] - 2 * 10.0 * np.cos(0.5)) < 1e-9
