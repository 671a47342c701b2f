"""Scan-to-model matching on synthetic cities with a known LiDAR pose: recovery from a guess
1.5 m / 2 deg off, the gates (jump, fitness, no model nearby) with their reasons, and the
featureless corridor of Shetty & Gao Fig. 5, where the information matrix must leave the
along-corridor direction unconstrained."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.citymodel.calibration import MatchCovarianceModel
from pgnss_graph.citymodel.footprints import Footprint, rectangle
from pgnss_graph.citymodel.mesh import RayScene, TriangleMesh, extrude, ground_plane
from pgnss_graph.citymodel.scan_matching import MatchSettings, ModelCloud, match_scan
from pgnss_graph.lidar.features import extract_features

# A small irregular (not periodic) city: five buildings around a square, ground at z = 0.
CITY = [Footprint(rectangle(-25.0, 20.0, 30.0, 14.0), 0.0, 30.0, "a"),
        Footprint(rectangle(15.0, 22.0, 20.0, 18.0, 0.3), 0.0, 20.0, "b"),
        Footprint(rectangle(-10.0, -22.0, 40.0, 12.0), 0.0, 25.0, "c"),
        Footprint(rectangle(30.0, -18.0, 12.0, 12.0), 0.0, 15.0, "d"),
        Footprint(np.array([[45.0, 0.0], [60.0, 5.0], [55.0, 20.0], [40.0, 12.0]]), 0.0, 18.0, "e")]
# Two parallel walls 600 m long (beyond the 100 m LiDAR range), 14 m apart: nothing along x.
CORRIDOR = [Footprint(rectangle(0.0, 12.0, 600.0, 10.0), 0.0, 20.0, "north"),
            Footprint(rectangle(0.0, -12.0, 600.0, 10.0), 0.0, 20.0, "south")]
YAW_TRUE = 0.4
T_TRUE = None  # set below


def _pose(x, y, z, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [x, y, z]
    return T


T_TRUE = _pose(2.0, 1.0, 1.8, YAW_TRUE)   # LiDAR 1.8 m above the ground


def _yaw(T):
    return float(np.arctan2(T[1, 0], T[0, 0]))


def simulate_scan(footprints, T_map_lidar, columns=1024, noise_m=0.01, seed=0):
    """A 32-beam spinning LiDAR (-30...+10 deg, ``columns`` azimuths, 100 m range) ray cast
    against the extruded buildings and the ground; points in the LiDAR frame, with ring ids."""
    mesh, _ = extrude(footprints)
    scene = RayScene(TriangleMesh.merge([mesh, ground_plane(-400, 400, -400, 400)]))
    el = np.deg2rad(np.linspace(-30.0, 10.0, 32))
    az = np.linspace(-np.pi, np.pi, columns, endpoint=False)
    E, A = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    ring = np.repeat(np.arange(32), columns)
    t, _, _ = scene.cast(np.repeat(T_map_lidar[None, :3, 3], len(d), 0), d @ T_map_lidar[:3, :3].T)
    ok = t < 100.0
    r = t[ok] + noise_m * np.random.default_rng(seed).standard_normal(ok.sum())
    return d[ok] * r[:, None], ring[ok]


@pytest.fixture(scope="module")
def city():
    pts, ring = simulate_scan(CITY, T_TRUE)
    return ModelCloud(CITY), pts, extract_features(pts, ring)


@pytest.fixture(scope="module", params=[
    1024, 1800, 512,  # grazing walls at 0.7 deg steps: features.max_incidence_deg keeps their fake edges out
])
def corridor(request):
    """The corridor scan at 1024 columns (the simulator's, an Ouster's), 1800 (a Velodyne at
    10 Hz), 512."""
    T = _pose(0.0, 0.0, 1.8, 0.0)
    pts, ring = simulate_scan(CORRIDOR, T, columns=request.param)
    return ModelCloud(CORRIDOR), pts, extract_features(pts, ring), T


def _guess(dx, dy, dyaw_deg, dz=0.0, T=T_TRUE):
    return _pose(T[0, 3] + dx, T[1, 3] + dy, T[2, 3] + dz, _yaw(T) + np.deg2rad(dyaw_deg))


def test_the_synthetic_scan_sees_walls_and_ground(city):
    _, pts, f = city
    z_map = (pts @ T_TRUE[:3, :3].T + T_TRUE[:3, 3])[:, 2]
    assert len(pts) > 20000
    assert 0.2 < np.mean(np.abs(z_map) < 0.05) < 0.8          # ground and walls both present
    assert len(f) > 300


@pytest.mark.parametrize("dx, dy, dyaw, dz", [
    (1.5 * np.cos(1.0), 1.5 * np.sin(1.0), 2.0, 0.0),
    (-1.5, 0.0, -2.0, 0.0),
    (0.0, -1.5, 2.0, 1.0),          # and the height 1 m off (levelled on the ground first)
    (1.06, -1.06, -2.0, -2.0),
])
def test_recovers_the_true_pose_from_a_guess_1_5_m_and_2_deg_off(city, dx, dy, dyaw, dz):
    model, pts, f = city
    m = match_scan(model, pts, _guess(dx, dy, dyaw, dz), f)
    assert m.ok, m.reason
    err = m.T_map_lidar[:3, 3] - T_TRUE[:3, 3]
    dyaw_deg = np.rad2deg(_yaw(m.T_map_lidar) - YAW_TRUE)
    assert np.linalg.norm(err[:2]) < 0.03 and abs(err[2]) < 0.03 and abs(dyaw_deg) < 0.05
    # the rotation stays a rotation, level (the truth has no roll or pitch)
    R = m.T_map_lidar[:3, :3]
    assert R.T @ R == pytest.approx(np.eye(3), abs=1e-9) and abs(R[2, 2] - 1.0) < 1e-4
    assert m.jump_m == pytest.approx(np.hypot(dx, dy), abs=0.03)
    assert m.fitness > 0.8 and m.n_features >= model.s.min_features
    # the scene constrains both horizontal directions
    w = np.linalg.eigvalsh(m.info_map[:2, :2])
    assert w[0] > 0.1 * w[1] > 0


def test_jump_gate_rejects_a_correct_match_that_moved_too_far(city):
    model, pts, f = city
    strict = ModelCloud(CITY, MatchSettings(max_jump_m=1.0))
    m = match_scan(strict, pts, _guess(1.5, 0.0, 2.0), f)
    assert np.linalg.norm(m.T_map_lidar[:2, 3] - T_TRUE[:2, 3]) < 0.03   # converged ...
    assert not m.ok and m.reason.startswith("jump 1.5 m")                # ... but gated


@pytest.mark.parametrize("ang_deg", range(0, 360, 45))
def test_a_guess_20_m_off_is_rejected_with_a_reason(city, ang_deg):
    # Gates for an exact map: at the true pose 0.9 of the scan lies on the model (above);
    # ICP started 20 m off settles in a local minimum where ground points (0.45 of the scan)
    # and a few walls still match, fitness 0.28-0.48.
    model, pts, f = city
    s = MatchSettings(min_fitness=0.6)
    exact = ModelCloud(CITY, s)
    a = np.deg2rad(ang_deg)
    m = match_scan(exact, pts, _guess(20.0 * np.cos(a), 20.0 * np.sin(a), 0.0), f)
    err = np.linalg.norm(m.T_map_lidar[:2, 3] - T_TRUE[:2, 3])
    assert err > 5.0                       # it did not find the truth from there ...
    assert not m.ok                        # ... and says so
    assert m.reason.split()[0] in ("fitness", "inlier", "jump"), m.reason
    # while the same settings accept the near guess
    near = match_scan(exact, pts, _guess(1.5 * np.cos(a), 1.5 * np.sin(a), 2.0), f)
    assert near.ok and np.linalg.norm(near.T_map_lidar[:2, 3] - T_TRUE[:2, 3]) < 0.03


@pytest.mark.parametrize("ang_deg", range(0, 360, 45))
def test_the_structure_gate_rejects_minima_the_ground_carries(city, ang_deg):
    # With the default (OSM-grade) fitness gate of 0.35 the ground alone lifts wrong minima 18-21
    # m off over it (fitness 0.38-0.48); few of their points above the ground are on modelled
    # walls, against most at the truth.
    model, pts, f = city
    a = np.deg2rad(ang_deg)
    guess = _guess(20.0 * np.cos(a), 20.0 * np.sin(a), 0.0)
    ungated = match_scan(ModelCloud(CITY, MatchSettings(min_structure_share=0.0)), pts, guess, f)
    m = match_scan(model, pts, guess, f)
    assert m.fitness == pytest.approx(ungated.fitness) and np.linalg.norm(m.T_map_lidar[:2, 3] - T_TRUE[:2, 3]) > 5.0
    assert m.structure_share < model.s.min_structure_share and not m.ok
    if ungated.fitness >= model.s.min_fitness:
        assert ungated.ok and m.reason.startswith("structure share")
    near = match_scan(model, pts, _guess(0.5, 0.3, 1.0), f)
    assert near.ok and near.structure_share > 0.7 and near.wall_fitness < near.fitness


def test_structure_share_does_not_depend_on_how_much_road_is_seen(city):
    # The same correct match with the scan's ground thinned to a tenth, and whole: the share of
    # the whole scan on walls moves with it, the share of what stands above the ground does not.
    model, pts, f = city
    z = (pts @ T_TRUE[:3, :3].T + T_TRUE[:3, 3])[:, 2]
    ground, rest = pts[z < 0.3], pts[z >= 0.3]
    few = match_scan(model, np.vstack([rest, ground[::10]]), _guess(0.3, 0.2, 0.5))
    many = match_scan(model, pts, _guess(0.3, 0.2, 0.5))
    assert few.ok and many.ok
    assert many.wall_fitness < few.wall_fitness - 0.05  # measured 0.60 against 0.68
    assert many.structure_share == pytest.approx(few.structure_share, abs=0.05)


def test_a_scan_of_ground_alone_fits_but_is_not_on_the_walls(city):
    model, pts, _ = city
    z = (pts @ T_TRUE[:3, :3].T + T_TRUE[:3, 3])[:, 2]
    m = match_scan(model, pts[z < 0.2], _guess(0.5, 0.3, 1.0))
    assert m.fitness > 0.7 and m.wall_fitness < 0.15   # the wall bases' samples reach the ground near them
    assert not m.ok and m.reason.startswith("structure share") and m.structure_share == 0.0


def test_guess_away_from_the_model_and_too_small_a_scan(city):
    model, pts, f = city
    m = match_scan(model, pts, _guess(500.0, 0.0, 0.0), f)
    assert not m.ok and m.reason.startswith("only 0 model points within 50 m")
    assert np.array_equal(m.T_map_lidar, _guess(500.0, 0.0, 0.0))   # the guess is handed back
    m = match_scan(model, pts[:50], T_TRUE)
    assert not m.ok and m.reason == "scan has 50 finite points"
    bad = pts.copy()
    bad[:, 0] = np.nan
    assert match_scan(model, bad, T_TRUE).reason == "scan has 0 finite points"


def test_corridor_leaves_the_along_axis_unconstrained(corridor):
    model, pts, f, T = corridor
    guess = _guess(3.0, 0.5, 1.0, T=T)
    m = match_scan(model, pts, guess, f)
    err = m.T_map_lidar[:3, 3] - T[:3, 3]
    # across the corridor and in height ICP finds the truth; along it nothing pulls it back:
    # it stays where the guess put it (Fig. 5)
    assert abs(err[1]) < 0.05 and abs(err[2]) < 0.05
    assert abs(err[0] - 3.0) < 0.2
    # the information matrix shows it: the weakest horizontal direction is x, with a small
    # fraction of the across-corridor information
    w, v = np.linalg.eigh(m.info_map[:2, :2])
    assert abs(v[0, 0]) > 0.99
    assert w[0] < 0.01 * w[1]
    # so the stated covariance is widest along the corridor: 10x the across-corridor standard
    # deviation in the scaled feature covariance alone, and still the widest axis once the
    # (isotropic horizontal) map-error floor is added
    P0 = MatchCovarianceModel(floor_h_m=0.0, floor_v_m=0.0).covariance(m.info_map)
    assert np.sqrt(P0[0, 0] / P0[1, 1]) > 10.0
    w, v = np.linalg.eigh(MatchCovarianceModel().covariance(m.info_map))
    assert abs(v[0, 2]) > 0.99


def test_corridor_information_is_much_weaker_along_than_the_city(city, corridor):
    cm, cpts, cf = city
    rm, rpts, rf, T = corridor
    mc = match_scan(cm, cpts, _guess(1.0, 0.5, 1.0), cf)
    mr = match_scan(rm, rpts, _guess(1.0, 0.5, 1.0, T=T), rf)
    wc = np.linalg.eigvalsh(mc.info_map[:2, :2])
    wr = np.linalg.eigvalsh(mr.info_map[:2, :2])
    assert wc[0] / wc[1] > 30 * (wr[0] / wr[1])


def test_information_uses_the_model_plane_of_each_matched_surface():
    """Surface features whose scan normals lean by 30 deg (still within the agreement test) give
    the information of the model plane they lie on: sum over features of
    n n^T / (a_u d) + (I - n n^T) / (b_u d), n the wall normal, d the range (eqs. 7-8, 14)."""
    from pgnss_graph.lidar.features import SURFACE, FeatureSettings, Features

    T = _pose(0.0, 0.0, 1.8, 0.0)
    pts, _ = simulate_scan(CORRIDOR, T)
    xs = np.linspace(-20.0, 20.0, 41)
    side = np.where(np.arange(41) % 2 == 0, 1.0, -1.0)          # alternate north / south wall
    fp = np.column_stack([xs, 7.0 * side, np.full(41, 1.0)])      # LiDAR frame = map - (0, 0, 1.8)
    tilt = np.deg2rad(30.0)
    axis = np.column_stack([np.full(41, np.sin(tilt)), -side * np.cos(tilt), np.zeros(41)])
    f = Features(fp, np.full(41, SURFACE), axis, np.linalg.norm(fp, axis=1))
    s = FeatureSettings()
    m = match_scan(ModelCloud(CORRIDOR), pts, T, f, s)
    assert m.ok and m.n_features == 41
    want = np.zeros((3, 3))
    for k in range(41):
        n = np.array([0.0, side[k], 0.0])
        d = np.linalg.norm(fp[k])
        want += np.outer(n, n) / (s.a_u * d) + (np.eye(3) - np.outer(n, n)) / (s.b_u * d)
    assert m.info_map == pytest.approx(want, rel=1e-6)
    # a normal leaning by more than the agreement test allows (about 37 deg) is not matched
    steep = np.deg2rad(50.0)
    f2 = Features(fp, f.kind, np.column_stack([np.full(41, np.sin(steep)), -side * np.cos(steep),
                                               np.zeros(41)]), f.range_m)
    assert match_scan(ModelCloud(CORRIDOR), pts, T, f2, s).n_features == 0
