"""NEES against an explicit e^T C^-1 e loop, and its band against scipy's chi-square quantiles
(the time-average of N values with d degrees of freedom: chi2.ppf([0.025, 0.975], N d) / N)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from pgnss_graph.evaluation.consistency import nees, nees_band


def _spd(rng, n, d):
    A = rng.standard_normal((n, d, d))
    return np.einsum("nij,nkj->nik", A, A) + 0.1 * np.eye(d)


@pytest.mark.parametrize("d", [1, 2, 3, 6])
def test_nees_against_an_explicit_loop(d):
    rng = np.random.default_rng(d)
    n = 200
    e = rng.standard_normal((n, d)) * 3.0
    C = _spd(rng, n, d)
    want = np.array([float(e[k] @ np.linalg.inv(C[k]) @ e[k]) for k in range(n)])
    got = nees(e, C)
    assert got.shape == (n,)
    assert got == pytest.approx(want, rel=1e-9)
    assert np.all(got > 0)


def test_nees_of_diagonal_covariances_is_a_sum_of_squared_z_scores():
    e = np.array([[3.0, 4.0, 0.0], [1.0, 1.0, 1.0]])
    sd = np.array([[1.0, 2.0, 5.0], [0.5, 0.25, 2.0]])
    C = np.array([np.diag(s ** 2) for s in sd])
    assert nees(e, C) == pytest.approx([9.0 + 4.0, 4.0 + 16.0 + 0.25])


def test_one_covariance_for_all_errors_broadcasts():
    rng = np.random.default_rng(1)
    e = rng.standard_normal((50, 3))
    C = _spd(rng, 1, 3)[0]
    assert nees(e, C) == pytest.approx(nees(e, np.broadcast_to(C, (50, 3, 3))), rel=1e-12)


@pytest.mark.parametrize("n, d", [(1, 1), (1, 3), (10, 2), (500, 3), (5000, 6)])
@pytest.mark.parametrize("level", [0.95, 0.99, 0.5])
def test_band_against_scipy(n, d, level):
    a = (1.0 - level) / 2.0
    lo, hi = nees_band(n, d, level)
    assert lo == pytest.approx(chi2.ppf(a, n * d) / n, rel=1e-12)
    assert hi == pytest.approx(chi2.ppf(1.0 - a, n * d) / n, rel=1e-12)
    assert lo < d < hi


def test_default_band_is_95_percent_and_narrows_with_n():
    assert nees_band(500, 3) == pytest.approx(tuple(chi2.ppf([0.025, 0.975], 1500) / 500))
    widths = [np.subtract(*nees_band(n, 3)[::-1]) for n in (10, 100, 1000)]
    assert widths[0] > widths[1] > widths[2] > 0


def test_band_holds_95_percent_of_simulated_averages():
    # Monte Carlo: time-averaged NEES of N draws of N(0, C_k) falls in the band ~95 % of the time
    rng = np.random.default_rng(11)
    N, d, trials = 40, 3, 2000
    C = _spd(rng, N, d)
    L = np.linalg.cholesky(C)
    lo, hi = nees_band(N, d)
    inside = 0
    for _ in range(trials):
        e = np.einsum("nij,nj->ni", L, rng.standard_normal((N, d)))
        inside += lo <= nees(e, C).mean() <= hi
    # binomial(2000, 0.95): sd 0.5 %; 4 sd either side
    assert abs(inside / trials - 0.95) < 0.02


def test_no_samples():
    lo, hi = nees_band(0, 3)
    assert np.isnan(lo) and np.isnan(hi)


def test_shapes_that_do_not_fit_are_clear_errors():
    e = np.ones((5, 3))
    with pytest.raises(ValueError, match=r"\(5, 3, 3\) or \(3, 3\).*got shape \(4, 3, 3\)"):
        nees(e, np.broadcast_to(np.eye(3), (4, 3, 3)))
    with pytest.raises(ValueError, match=r"\(N, n\) array"):
        nees(np.ones(3), np.eye(3))
    with pytest.raises(ValueError, match="dof >= 1"):
        nees_band(10, 0)
    with pytest.raises(ValueError, match="level"):
        nees_band(10, 3, 1.5)
