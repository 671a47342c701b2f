"""Scan features and their covariance (Shetty eqs. 2-14) against explicitly constructed scans.

The scans are rays of a 32-line spinning sensor cast analytically against a ground plane and two
perpendicular walls (``scenes.corner_scene``), so each point's plane, each plane's normal and
each crease line are known exactly. The information model is checked against its closed form:
a feature with unit axis a at range d has covariance d (alpha a a^T + beta (I - a a^T)), so its
information is (1/(d alpha)) a a^T + (1/(d beta)) (I - a a^T), written out here without eq. (3)'s basis.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pgnss_graph.lidar.features import (EDGE, SURFACE, FeatureSettings, Features, extract_features,
                                        feature_covariance, feature_information, rings_of)
from tests.conftest import data_path
from tests.lidar.scenes import cast, corner_edges, corner_scene, rotation

# The LOAM curvature of a right-angle crease grows with the angular step (about 3 x step in rad
# for this corner), so at the 0.2 deg step used here the corner has c ~ 0.01: below the default
# edge threshold (0.05, for coarser sensors). The geometry tests lower the threshold; everything
# else is the default.
EDGE_SETTINGS = FeatureSettings(edge_min_curvature=0.005)
VERTEX = np.array([8.0, 6.0, -1.8])  # where the walls and the ground meet: no single edge direction


@pytest.fixture(scope="module")
def corner():
    scan = cast(corner_scene())
    return scan, extract_features(scan.points, scan.ring, EDGE_SETTINGS)


def _angle_deg(u, v):
    """Angle between lines (sign-free), degrees, row-wise."""
    c = np.abs(np.sum(u * v, axis=-1)) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


def _plane_of(scan, pts):
    """Index of the constructed plane each feature point (a scan point) was cast on."""
    d, i = cKDTree(scan.points).query(pts)
    assert np.all(d < 1e-9)  # features are scan points
    return scan.plane[i]


def _closed_form_information(f: Features, s: FeatureSettings) -> np.ndarray:
    a = f.axis / np.linalg.norm(f.axis, axis=1, keepdims=True)
    out = np.zeros((3, 3))
    for aj, kind, d in zip(a, f.kind, f.range_m):
        alpha, beta = (s.a_u, s.b_u) if kind == SURFACE else (s.a_e, s.b_e)
        P = np.outer(aj, aj)
        out += P / (d * alpha) + (np.eye(3) - P) / (d * beta)
    return out


def _crease_distance(pts):
    lines = corner_edges()
    return np.min([np.linalg.norm((pts - q) - np.outer((pts - q) @ u, u), axis=1) for q, u in lines], axis=0)


def test_surface_normals_match_the_constructed_planes(corner):
    scan, f = corner
    planes = corner_scene()
    su = f.kind == SURFACE
    which = _plane_of(scan, f.points[su])
    normals = np.array([planes[k].normal for k in which])
    assert np.bincount(which, minlength=3).min() >= 30  # ground and both walls all give surfaces
    ang = _angle_deg(f.axis[su], normals)
    # exact away from the creases; next to one, the patch may take in a few points of the other
    # plane (patches straddling a crease are rejected when the lines above and below disagree)
    away = _crease_distance(f.points[su]) > 0.5
    assert away.mean() > 0.75 and ang[away].max() < 0.1
    assert ang.max() < 5.0
    assert np.allclose(np.linalg.norm(f.axis, axis=1), 1.0)


def test_surface_normals_under_range_noise():
    # 3 mm range noise: the normals scatter, but stay near the planes' normals. (The paper's 9
    # nearest neighbours of the whole scan lie along one scan line here and gave errors of
    # tens of degrees at this noise.)
    scan = cast(corner_scene(), noise_m=0.003, seed=4)
    f = extract_features(scan.points, scan.ring)
    su = f.kind == SURFACE
    planes = corner_scene()
    _, i = cKDTree(scan.points).query(f.points[su])
    ang = _angle_deg(f.axis[su], np.array([planes[k].normal for k in scan.plane[i]]))
    assert su.sum() > 200
    assert np.median(ang) < 1.0 and np.percentile(ang, 90) < 2.0 and ang.max() < 10.0


def test_edges_lie_on_and_follow_the_constructed_edges(corner):
    _, f = corner
    ed = f.kind == EDGE
    p, a = f.points[ed], f.axis[ed]
    lines = corner_edges()
    dist = np.array([np.linalg.norm((p - q) - np.outer((p - q) @ u, u), axis=1) for q, u in lines]).T
    k = dist.argmin(axis=1)
    away = np.linalg.norm(p - VERTEX, axis=1) > 0.5
    assert np.all(dist.min(axis=1) < 0.05)  # every edge is on a constructed crease
    on_corner = away & (k == 0)
    assert on_corner.sum() >= 10  # the vertical wall-wall corner is found along its height
    dirs = np.array([lines[j][1] for j in k])
    assert _angle_deg(a[away], dirs[away]).max() < 1.0


def test_grazing_walls_give_no_edges_only_with_the_incidence_exclusion():
    scan = cast(corner_scene())
    lines = corner_edges()

    def off_line(s):
        f = extract_features(scan.points, scan.ring, s)
        p = f.points[f.kind == EDGE]
        d = np.array([np.linalg.norm((p - q) - np.outer((p - q) @ u, u), axis=1) for q, u in lines])
        return int(np.sum(d.min(axis=0) > 0.3))

    # far along a wall the beam is nearly parallel to it, the point spacing grows along the ring
    # and the curvature of the flat wall is no longer small
    assert off_line(EDGE_SETTINGS.model_copy(update={"max_incidence_deg": None})) > 5
    assert off_line(EDGE_SETTINGS) == 0


def test_per_feature_covariance_shapes(corner):
    scan, f = corner
    s = EDGE_SETTINGS
    assert s.a_u < 0.01 * s.b_u and s.a_e > 100 * s.b_e  # the defaults' relations (DESIGN 5)
    planes = corner_scene()
    rng = np.random.default_rng(1)
    su = np.nonzero(f.kind == SURFACE)[0]
    ed = np.nonzero(f.kind == EDGE)[0]
    assert su.size and ed.size
    for j in np.concatenate([rng.choice(su, 20, replace=False), ed[:10]]):
        one = f.subset(np.arange(len(f)) == j)
        R = np.linalg.inv(feature_information(one, s))
        a, d = f.axis[j], f.range_m[j]
        v = np.cross(a, rng.normal(size=3))
        v /= np.linalg.norm(v)  # a direction across the axis
        w, vec = np.linalg.eigh(R)
        if f.kind[j] == SURFACE:
            n = planes[_plane_of(scan, f.points[j][None])[0]].normal
            assert a @ R @ a == pytest.approx(d * s.a_u, rel=1e-9)
            assert v @ R @ v == pytest.approx(d * s.b_u, rel=1e-9)
            assert _angle_deg(vec[:, 0], n) < 0.1  # least variance along the plane's normal
        else:
            assert a @ R @ a == pytest.approx(d * s.a_e, rel=1e-9)
            assert v @ R @ v == pytest.approx(d * s.b_e, rel=1e-9)
            assert _angle_deg(vec[:, 2], a) < 1e-6  # most variance along the edge


def _random_features(n, seed):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(n, 3))
    axis[:3] = [[1, 0, 0], [-1, 0, 0], [1, 1e-9, 0]]  # along x: eq. (3)'s normal degenerates
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    pts = rng.uniform(-30, 30, (n, 3))
    return Features(pts, rng.integers(0, 2, n), axis, rng.uniform(2, 60, n))


def test_information_matches_the_closed_form():
    s = FeatureSettings()
    f = _random_features(200, 0)
    I = feature_information(f, s)
    assert np.allclose(I, _closed_form_information(f, s), rtol=1e-10, atol=0)
    assert np.allclose(I, I.T, rtol=0, atol=1e-12 * np.abs(I).max())


def test_information_of_a_union_is_the_sum(corner):
    _, f = corner
    rng = np.random.default_rng(2)
    part = rng.integers(0, 3, len(f))
    parts = [feature_information(f.subset(part == k)) for k in range(3)]
    assert np.allclose(feature_information(f), sum(parts), rtol=1e-12, atol=0)
    # and across scans: two scans' features concatenated
    g = _random_features(50, 3)
    both = Features(np.vstack([f.points, g.points]), np.concatenate([f.kind, g.kind]),
                    np.vstack([f.axis, g.axis]), np.concatenate([f.range_m, g.range_m]))
    assert np.allclose(feature_information(both), feature_information(f) + feature_information(g),
                       rtol=1e-12, atol=0)


def test_covariance_is_the_inverse_of_the_information(corner):
    _, f = corner
    C, I = feature_covariance(f), feature_information(f)
    assert np.all(np.isfinite(C))
    assert np.allclose(C @ I, np.eye(3), atol=1e-9)
    assert np.all(np.linalg.eigvalsh(C) > 0)


def test_rotating_the_features_rotates_the_covariance(corner):
    _, f = corner
    C = feature_covariance(f)
    R = rotation([0.3, -0.5, 0.8], 1.1)
    Cr = feature_covariance(f.transformed(R, np.array([5.0, -2.0, 1.0])))
    assert np.allclose(Cr, R @ C @ R.T, rtol=1e-9, atol=1e-12 * np.abs(C).max())


@pytest.mark.parametrize("axis, deg, rtol, axis_deg", [
    ([0, 0, 1], 90.0, 0.02, 0.5),  # sectors map onto sectors: the same points are chosen
    ([1, 0, 0], 5.0, 0.02, 0.5),  # a small roll: the same points, tilted lines
    ([0.1, 0.2, 1.0], 50.0, 0.35, 2.0),  # other sectors and tilted lines: other points are chosen
])
def test_rotating_the_scan_rotates_the_covariance(corner, axis, deg, rtol, axis_deg):
    """Re-extracted from the rotated scan, the covariance is R C R^T up to the choice of
    features (which sector a point falls in depends on the frame)."""
    scan, f = corner
    C = feature_covariance(f)
    R = rotation(axis, np.radians(deg))
    Cr = feature_covariance(extract_features(scan.points @ R.T, scan.ring, EDGE_SETTINGS))
    E = R @ C @ R.T
    w0, v0 = np.linalg.eigh(E)
    w1, v1 = np.linalg.eigh(Cr)
    assert np.allclose(w1, w0, rtol=rtol)
    assert _angle_deg(v1[:, 2], v0[:, 2]) < axis_deg  # least-constrained direction
    assert np.linalg.norm(Cr - E) < rtol * np.linalg.norm(E)


@pytest.mark.parametrize("points", [np.zeros((0, 3)), np.full((5000, 3), np.nan),
                                    np.ones((30, 3)) * 5.0])
def test_no_usable_points_give_no_features_and_infinite_covariance(points):
    f = extract_features(points)
    assert len(f) == 0 and f.points.shape == (0, 3)
    assert np.all(feature_information(f) == 0)
    assert np.all(np.isinf(feature_covariance(f)))


def test_nan_points_are_dropped_before_the_scan_lines_are_found(corner):
    scan, f = corner
    rng = np.random.default_rng(5)
    bad = rng.random(len(scan.points)) < 0.05
    p = scan.points.copy()
    p[bad] = np.nan
    p[bad & (rng.random(len(p)) < 0.5), 1] = 3.0  # partly NaN rows too
    g = extract_features(p, scan.ring, EDGE_SETTINGS)
    ref = extract_features(scan.points[~bad], scan.ring[~bad], EDGE_SETTINGS)
    assert len(g) > 100 and np.array_equal(g.points, ref.points) and np.array_equal(g.axis, ref.axis)
    # without a ring field, the scan lines are found from the azimuth order of the finite points
    h = extract_features(p, None, EDGE_SETTINGS)
    assert np.array_equal(h.points, ref.points)


def test_a_single_plane_is_ill_conditioned_along_the_plane():
    scan = cast(corner_scene(wall_top=-5.0))  # walls below the ground: ground only
    assert set(np.unique(scan.plane)) == {0}
    s = FeatureSettings()
    f = extract_features(scan.points, scan.ring, s)
    assert len(f) > 50 and np.all(f.kind == SURFACE)
    I = feature_information(f, s)
    w, v = np.linalg.eigh(I)
    # explicit: sum_j 1/d_j (zz^T / a_u + (I - zz^T) / b_u)
    k = np.sum(1.0 / f.range_m)
    assert np.allclose(w, [k / s.b_u, k / s.b_u, k / s.a_u], rtol=1e-6)
    assert _angle_deg(v[:, 2], np.array([0.0, 0.0, 1.0])) < 0.1
    C = feature_covariance(f, s)
    assert np.all(np.isfinite(C))
    wc = np.linalg.eigvalsh(C)
    assert wc[-1] / wc[0] == pytest.approx(s.b_u / s.a_u, rel=1e-6)  # reported, not hidden
    # with no information along the plane at all the covariance says "unconstrained"
    assert np.all(np.isinf(feature_covariance(f, s.model_copy(update={"b_u": 1e15}))))


def test_bad_shapes_and_features_give_clear_errors():
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        extract_features(np.zeros((100, 2)))
    with pytest.raises(ValueError, match="ring"):
        extract_features(np.ones((100, 3)), np.zeros(99))
    f = _random_features(5, 0)
    f.axis[2] = np.nan
    with pytest.raises(ValueError, match="1 of 5 features"):
        feature_information(f)


def test_scan_lines_from_the_point_order():
    scan = cast(corner_scene())
    # KITTI storage: line by line, azimuth increasing from -pi
    assert np.array_equal(rings_of(scan.points), scan.ring)
    # a clockwise sensor (azimuth decreasing within each line)
    order = np.lexsort((-np.arange(len(scan.ring)), scan.ring))
    assert np.array_equal(rings_of(scan.points[order]), scan.ring[order])
    # jitter behind the sensor: a line overshooting -pi/pi by 3 points, then the next one
    # starting just before it (as in real KITTI scans)
    p = scan.points.copy()
    first = np.nonzero(np.diff(scan.ring))[0] + 1
    for b in first[:10]:
        p[b:b + 3] = p[b - 3:b][::-1] * [1, -1, 1]  # mirror to the other side of the +-pi line
    r = rings_of(p)
    assert r.max() == scan.ring.max()
    assert np.mean(r == scan.ring) > 0.999
    # column order (all lines interleaved): no lines in the order, elevation bins instead
    col = np.lexsort((scan.ring, np.round(np.arctan2(scan.points[:, 1], scan.points[:, 0]), 6)))
    rc = rings_of(scan.points[col])
    pairs = set(zip(rc.tolist(), scan.ring[col].tolist()))
    assert len(pairs) == len(np.unique(scan.ring))  # one bin per line and one line per bin


@pytest.mark.realdata
def test_kitti_scan_lines():
    """A real HDL-64E scan: 64 lasers (65 runs, the sweep starts mid-line), each with a narrow
    elevation band. (The earlier wrap test found 37 and merged whole blocks of lines.)"""
    f = data_path("kitti00-scan-pairs-gt", "velodyne", "000094.bin")
    p = np.fromfile(f, dtype="<f4").reshape(-1, 4)[:, :3].astype(float)
    r = rings_of(p)
    el = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
    assert 64 <= r.max() + 1 <= 66
    spread = [np.percentile(el[r == k], 95) - np.percentile(el[r == k], 5) for k in np.unique(r)]
    assert max(spread) < 3.0  # the vertical field is 26.9 deg: merged lines would spread far more
    feats = extract_features(p)  # chosen on every second line (FeatureSettings.max_lines): 251 of 478 surfaces
    assert (feats.kind == SURFACE).sum() > 200 and np.all(np.isfinite(feature_covariance(feats)))
    # road surfaces near the car (the sensor is 1.73 m up): normals near the vertical (the road
    # is not exactly level in the sensor frame; the 9 nearest neighbours gave a 16 deg median)
    su = feats.kind == SURFACE
    road = su & (np.abs(feats.points[:, 2] + 1.73) < 0.15) & (feats.range_m < 20)
    tilt = _angle_deg(feats.axis[road], np.array([0.0, 0.0, 1.0]))
    assert road.sum() > 100 and np.median(tilt) < 5.0


def _reference_selection(points, ring, s):
    """The feature selection written out line by line, point by point: the curvature from the
    explicit sum over each point's 2w neighbours (not cumulative sums), the range-jump and
    grazing exclusions pair by pair, and the greedy choice per azimuth sector. Returns the
    chosen (point, kind) pairs in the order lines, sectors and kinds are visited."""
    w = s.half_window
    rng_m = np.linalg.norm(points, axis=1)
    keep = (rng_m >= s.min_range_m) & (rng_m <= s.max_range_m)
    points, ring = points[keep], ring[keep]
    chosen = []
    cos_limit = 1.0 / np.cos(np.radians(s.max_incidence_deg))
    for r in sorted(set(ring.tolist())):
        x = points[ring == r]
        az = np.arctan2(x[:, 1], x[:, 0])
        o = np.argsort(az, kind="stable")
        x, az = x[o], az[o]
        n = len(x)
        if n < 4 * (2 * w + 1):
            continue
        d = np.linalg.norm(x, axis=1)
        jump = [abs(d[j + 1] - d[j]) > s.max_range_jump * min(d[j], d[j + 1]) for j in range(n - 1)]
        steep = []
        for j in range(n - 1):
            normal_gap = min(d[j], d[j + 1]) * (az[j + 1] - az[j])
            steep.append(normal_gap > 0 and np.linalg.norm(x[j + 1] - x[j]) / normal_gap > cos_limit)
        curv = {}
        for i in range(w, n - w):
            if any(jump[max(i - w, 0):min(i + w, n - 1)]):
                continue
            if 1 <= i <= n - 2 and steep[i - 1] and steep[i]:
                continue
            diff = sum(x[i] - x[j] for j in range(i - w, i + w + 1) if j != i)
            curv[i] = np.linalg.norm(diff) / (2 * w * d[i])
        sector = {i: min(int((az[i] + np.pi) / (2 * np.pi) * 4), 3) for i in curv}
        taken = set()
        for sec in range(4):
            cand = sorted((i for i in curv if sector[i] == sec), key=lambda i: curv[i])
            for kind, order, limit in ((EDGE, cand[::-1], s.n_edge_per_sector),
                                       (SURFACE, cand, s.n_surface_per_sector)):
                got = 0
                for q in order:
                    if got >= limit or (kind == EDGE and curv[q] <= s.edge_min_curvature) \
                            or (kind == SURFACE and curv[q] >= s.surface_max_curvature):
                        break
                    if q in taken:
                        continue
                    chosen.append((x[q], kind))
                    taken.update(range(q - w, q + w + 1))
                    got += 1
    return chosen


def test_the_selection_is_the_line_by_line_one():
    """The vectorised pass over all lines chooses what the per-point reference chooses, in the
    same order; only points without a usable normal or edge direction are then dropped."""
    scan = cast(corner_scene(), n_rings=16, n_cols=900, noise_m=0.01, seed=3)
    shuffled = np.random.default_rng(1).permutation(len(scan.points))  # the scan's order must not matter
    pts, ring = scan.points[shuffled], scan.ring[shuffled]
    ref = _reference_selection(pts, ring, EDGE_SETTINGS)
    got = extract_features(pts, ring, EDGE_SETTINGS)
    assert len(got) >= 0.5 * len(ref) and len(got) > 50
    k = 0  # got must be a subsequence of ref, kinds included
    for p, kind in zip(got.points, got.kind):
        while k < len(ref) and not (np.array_equal(ref[k][0], p) and ref[k][1] == kind):
            k += 1
        assert k < len(ref), "a chosen point the reference did not choose, or out of order"
        k += 1


def test_a_dense_sensor_chooses_features_on_every_second_line():
    """FeatureSettings.max_lines (32): a 64-line scan's features lie on its even lines only,
    about half as many as from every line, with normals as exact as before; a 32-line scan's
    are the same with and without the cap."""
    scan = cast(corner_scene(), n_rings=64, n_cols=1024)
    ring_of = {tuple(p): r for p, r in zip(scan.points, scan.ring)}
    capped = extract_features(scan.points, scan.ring, EDGE_SETTINGS)
    every = extract_features(scan.points, scan.ring, EDGE_SETTINGS.model_copy(update={"max_lines": None}))
    rings = np.array([ring_of[tuple(p)] for p in capped.points])
    assert np.all(rings % 2 == 0) and len(np.unique(rings)) > 20
    assert np.any(np.array([ring_of[tuple(p)] for p in every.points]) % 2 == 1)
    assert 0.35 * len(every) < len(capped) < 0.65 * len(every)
    su = capped.kind == SURFACE
    planes = corner_scene()
    normals = np.array([planes[k].normal for k in _plane_of(scan, capped.points[su])])
    away = _crease_distance(capped.points[su]) > 0.5
    assert away.mean() > 0.75 and _angle_deg(capped.axis[su][away], normals[away]).max() < 0.1
    s32 = cast(corner_scene(), n_rings=32, n_cols=1024)
    a = extract_features(s32.points, s32.ring, EDGE_SETTINGS)
    b = extract_features(s32.points, s32.ring, EDGE_SETTINGS.model_copy(update={"max_lines": None}))
    assert np.array_equal(a.points, b.points) and np.array_equal(a.axis, b.axis)
