"""Deterministic RANSAC plane fit against explicitly constructed planes."""
import numpy as np
import pytest

from pgnss_graph.perception.plane_fit import ransac_plane


def _wall_with_clutter(seed=3):
    rng = np.random.default_rng(seed)
    # the plane 0.6 x + 0.8 y = 10 (a vertical wall), 2 cm noise, plus 40 % clutter
    s, z = rng.uniform(-10, 10, 600), rng.uniform(0, 15, 600)
    n = np.array([0.6, 0.8, 0.0])
    along = np.array([-0.8, 0.6, 0.0])
    wall = 10 * n + s[:, None] * along + z[:, None] * [0, 0, 1] + rng.normal(0, 0.02, (600, 1)) * n
    clutter = rng.uniform([-5, -5, 0], [15, 15, 15], (400, 3))
    clutter = clutter[np.abs(clutter @ n - 10) > 1.0]
    return np.vstack([wall, clutter]), n


def test_recovers_the_constructed_plane_and_its_inliers():
    pts, n = _wall_with_clutter()
    plane, inl = ransac_plane(pts, 0.1, 150)
    sign = np.sign(plane[:3] @ n)
    assert np.allclose(sign * plane[:3], n, atol=2e-3)
    assert abs(sign * plane[3] + 10.0) < 0.01
    assert set(inl.tolist()) == set(range(600))  # every wall point, no clutter


def test_repeated_calls_give_the_same_plane():
    pts, _ = _wall_with_clutter(5)
    pts = pts[::7]  # small noisy cluster: ties between hypotheses are likely
    ref = ransac_plane(pts, 0.3, 150)
    for _ in range(20):
        plane, inl = ransac_plane(pts, 0.3, 150)
        assert np.array_equal(plane, ref[0]) and np.array_equal(inl, ref[1])


def test_degenerate_input_is_a_clear_error():
    with pytest.raises(ValueError, match="at least 3"):
        ransac_plane(np.zeros((2, 3)), 0.1)
    line = np.c_[np.arange(10.0), np.zeros(10), np.zeros(10)]
    with pytest.raises(ValueError, match="collinear"):
        ransac_plane(line, 0.1)


def test_wall_extent_percentiles_are_numpys_bit_for_bit():
    from pgnss_graph.perception.surfaces import percentiles_1_99

    rng = np.random.default_rng(5)
    for n in [1, 2, 3, 7, 100, 101, 1000, 2999]:
        for _ in range(20):
            a = rng.normal(0.0, rng.uniform(0.1, 50.0), n)
            if n > 3:
                a[: n // 3] = np.round(a[: n // 3], 1)  # ties, as quantised heights give
            assert percentiles_1_99(a) == (np.percentile(a, 1), np.percentile(a, 99))


def test_row_cross_products_are_numpys_bit_for_bit():
    from pgnss_graph.linalg import cross_rows

    rng = np.random.default_rng(6)
    a, b = rng.normal(size=(500, 3)), 1e3 * rng.normal(size=(500, 3))
    assert np.array_equal(cross_rows(a, b), np.cross(a, b))
    assert np.array_equal(cross_rows(a[:1], b), np.cross(a[:1], b))  # a single row against many
