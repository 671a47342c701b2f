"""Terrain: the height field's bound and derivatives, a vehicle that follows it with consistent
motion and the grade's pitch, and a world standing on it."""

import numpy as np
import pytest

from pgnss_graph.sim.scenario import City, MapErrors, Vehicle
from pgnss_graph.sim.terrain import Terrain
from pgnss_graph.sim.trajectory import Trajectory

CORNERS = np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 200.0], [0.0, 200.0]])


@pytest.fixture(scope="module")
def terrain():
    return Terrain(0.08, (500.0, 1500.0), np.random.default_rng(4))


def test_grade_bound_and_analytic_derivatives(terrain):
    xy = np.random.default_rng(0).uniform(-500, 1500, (4000, 2))
    g = terrain.gradient(xy)
    grade = np.linalg.norm(g, axis=1)
    assert grade.max() <= 0.08 + 1e-12 and grade.max() > 0.04  # steep somewhere, never beyond
    h = 1e-3
    for i, e in enumerate(np.eye(2)):
        fd = (terrain.height_m(xy + h * e) - terrain.height_m(xy - h * e)) / (2 * h)
        assert np.allclose(fd, g[:, i], atol=1e-7)
        fd2 = (terrain.gradient(xy + h * e) - terrain.gradient(xy - h * e)) / (2 * h)
        assert np.allclose(fd2, terrain.hessian(xy)[:, :, i], atol=1e-7)


@pytest.fixture(scope="module")
def hilly(terrain):
    return Trajectory(CORNERS, Vehicle(laps=1, stop_probability=0.0), np.random.default_rng(1), terrain)


def test_vehicle_follows_the_terrain_with_consistent_motion(hilly, terrain):
    t = np.arange(10.0, hilly.duration_s - 10.0, 0.37)
    m = hilly.sample(t)
    assert np.allclose(m.pos_enu_m[:, 2] - terrain.height_m(m.pos_enu_m[:, :2]), hilly.cfg.body_height_m)
    assert np.ptp(m.pos_enu_m[:, 2]) > 2.0  # it climbs
    h = 1e-3
    m0, m1 = hilly.sample(t - h), hilly.sample(t + h)
    assert np.max(np.abs((m1.pos_enu_m - m0.pos_enu_m) / (2 * h) - m.vel_enu_m_s)) < 1e-3
    acc_fd = (m1.vel_enu_m_s - m0.vel_enu_m_s) / (2 * h)
    assert (np.max(np.abs(acc_fd - m.acc_enu_m_s2), axis=1) < 1e-2).mean() > 0.95
    dr = (m1.R_enu_body() - m0.R_enu_body()) / (2 * h)
    w = np.einsum("nji,njk->nik", m.R_enu_body(), dr)
    omega_fd = np.column_stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]])
    assert np.max(np.abs(omega_fd - m.omega_body_rad_s)) < 2e-3


def test_pitch_follows_the_grade(hilly, terrain):
    flat = Trajectory(CORNERS, Vehicle(laps=1, stop_probability=0.0), np.random.default_rng(1))
    t = np.arange(5.0, hilly.duration_s - 5.0, 0.5)
    m, f = hilly.sample(t), flat.sample(t)
    # The body's forward axis climbs with the road: its vertical component over its horizontal
    # one is the grade along the heading (plus the same suspension pitch as on flat ground).
    g = terrain.gradient(m.pos_enu_m[:, :2])
    along = g[:, 0] * np.cos(m.yaw_rad) + g[:, 1] * np.sin(m.yaw_rad)
    assert np.allclose(m.pitch_rad - f.pitch_rad, -np.arctan(along), atol=1e-9)
    # Climbing (along > 0) lifts the nose: the body x axis points up the slope.
    x_body = m.R_enu_body()[:, :, 0]
    steep = np.abs(along) > 0.03
    assert steep.sum() > 5 and np.all(np.sign(x_body[steep, 2]) == np.sign(along[steep]))
    assert np.degrees(np.abs(m.pitch_rad - f.pitch_rad)).max() > 1.5


def test_world_and_map_stand_on_the_terrain(terrain):
    from pgnss_graph.citymodel.mesh import RayScene
    from pgnss_graph.sim.city import build_world
    from pgnss_graph.sim.citymap import perturb_map

    cfg = City(n_blocks_east=2, n_blocks_north=2)
    world = build_world(cfg, np.random.default_rng(5), None, terrain)
    for b in world.buildings:
        if b.kind == "tower":
            continue
        # Each building stands at the lowest ground under its lot: no corner floats.
        assert b.base_m <= terrain.height_m(b.xy_m).min() + 1e-9
    # The ground mesh is the terrain (plus a few centimetres of bumps) in the streets.
    scene = RayScene(world.solid)
    xy = np.array([[x, y] for x in world.grid.x_coords_m for y in np.linspace(20, 150, 5)])
    o = np.column_stack([xy, np.full(len(xy), 500.0)])
    t, _, _ = scene.cast(o, np.tile([0.0, 0.0, -1.0], (len(xy), 1)))
    z = 500.0 - t
    street = np.isfinite(t) & (np.abs(z - terrain.height_m(xy)) < 0.2)
    assert street.mean() > 0.7  # the rest are furniture, trees' trunks, parked cars
    m = perturb_map(world.lots, MapErrors(), np.random.default_rng(2), terrain)
    base_err = np.array([f.base_m - terrain.height_m(f.xy_m.mean(axis=0)) for f in m])
    assert 0.2 < np.std(base_err) < 1.0  # the map's own terrain error (base_sigma_m 0.5)
    osm = perturb_map(world.lots, MapErrors(terrain=False), np.random.default_rng(2), terrain)
    assert all(f.base_m == 0.0 for f in osm)
