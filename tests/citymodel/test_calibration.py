"""Calibration of the match covariance R = scale R_L + diag(fh^2, fh^2, fv^2): maximum
likelihood on errors drawn from known constants recovers them within their Cramer-Rao bounds
(computed here from the Fisher information), and the NEES check separates the true model from
one off by 4x."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2, multivariate_normal, special_ortho_group

from pgnss_graph.citymodel.calibration import MatchCovarianceModel, consistency, fit

TRUE = MatchCovarianceModel(scale=40.0, floor_h_m=1.2, floor_v_m=0.4)
N = 500


def _infos(rng, n):
    """Information matrices of random orientation with eigenvalues log-uniform in 0.5...2000
    1/m^2: some matches dominated by the feature term, others by the floor, so both identify."""
    R = special_ortho_group.rvs(3, size=n, random_state=rng)
    lam = 10.0 ** rng.uniform(-0.3, 3.3, size=(n, 3))
    return np.einsum("nij,nj,nkj->nik", R, lam, R)


def _explicit_cov(m: MatchCovarianceModel, info: np.ndarray) -> np.ndarray:
    return m.scale * np.linalg.inv(info) + np.diag([m.floor_h_m ** 2, m.floor_h_m ** 2, m.floor_v_m ** 2])


@pytest.fixture(scope="module")
def sample():
    rng = np.random.default_rng(20240611)
    infos = _infos(rng, N)
    C = np.array([_explicit_cov(TRUE, i) for i in infos])
    e = np.einsum("nij,nj->ni", np.linalg.cholesky(C), rng.standard_normal((N, 3)))
    return e, infos, C


def _crb(infos, m: MatchCovarianceModel) -> np.ndarray:
    """Cramer-Rao standard deviations of (scale, floor_h, floor_v) for zero-mean Gaussian errors:
    F_ij = 1/2 sum_k tr(C_k^-1 dC_k/dth_i C_k^-1 dC_k/dth_j)."""
    F = np.zeros((3, 3))
    for I in infos:
        C = _explicit_cov(m, I)
        Ci = np.linalg.inv(C)
        dC = [np.linalg.inv(I), 2.0 * m.floor_h_m * np.diag([1.0, 1.0, 0.0]),
              2.0 * m.floor_v_m * np.diag([0.0, 0.0, 1.0])]
        for i in range(3):
            for j in range(3):
                F[i, j] += 0.5 * np.trace(Ci @ dC[i] @ Ci @ dC[j])
    return np.sqrt(np.diag(np.linalg.inv(F)))


def test_covariance_formula_and_unconstrained_directions():
    rng = np.random.default_rng(3)
    infos = _infos(rng, 20)
    for I in infos:
        assert TRUE.covariance(I) == pytest.approx(_explicit_cov(TRUE, I), rel=1e-9)
    # batched form gives the same matrices
    assert TRUE.covariance(infos) == pytest.approx(np.array([_explicit_cov(TRUE, I) for I in infos]),
                                                   rel=1e-9)
    # no information along y: a huge variance there instead of an error; the rest is exact
    P = TRUE.covariance(np.diag([100.0, 0.0, 400.0]))
    assert P[1, 1] > 1e12 and P[0, 0] == pytest.approx(40.0 / 100 + 1.44) and P[2, 2] == pytest.approx(0.1 + 0.16)


def test_fit_recovers_the_true_constants_within_the_cramer_rao_bound(sample):
    e, infos, _ = sample
    got = fit(e, infos)
    sd = _crb(infos, TRUE)
    est = np.array([got.scale, got.floor_h_m, got.floor_v_m])
    ref = np.array([TRUE.scale, TRUE.floor_h_m, TRUE.floor_v_m])
    assert np.all(sd / ref < 0.12)                 # the sample does identify each constant ...
    assert np.all(np.abs(est - ref) < 4.0 * sd), (est, ref, sd)   # ... and the fit finds them


def test_fit_is_the_maximum_of_the_likelihood(sample):
    e, infos, _ = sample
    got = fit(e, infos)

    def loglik(m):
        return sum(multivariate_normal(np.zeros(3), _explicit_cov(m, I)).logpdf(x) for x, I in zip(e, infos))

    best = loglik(got)
    assert best >= loglik(TRUE) - 1e-6
    for dx in ([1.1, 1, 1], [0.9, 1, 1], [1, 1.05, 1], [1, 0.95, 1], [1, 1, 1.05], [1, 1, 0.95]):
        near = MatchCovarianceModel(scale=got.scale * dx[0], floor_h_m=got.floor_h_m * dx[1],
                                    floor_v_m=got.floor_v_m * dx[2])
        assert best > loglik(near)


def test_fit_does_not_depend_on_the_start(sample):
    e, infos, _ = sample
    a = fit(e, infos)
    b = fit(e, infos, MatchCovarianceModel(scale=2000.0, floor_h_m=0.05, floor_v_m=3.0))
    assert [b.scale, b.floor_h_m, b.floor_v_m] == pytest.approx([a.scale, a.floor_h_m, a.floor_v_m], rel=0.01)


def test_consistency_of_the_true_model_and_of_models_off_by_4x(sample):
    e, infos, C = sample
    c = consistency(e, infos, TRUE)
    explicit = np.array([x @ np.linalg.solve(P, x) for x, P in zip(e, C)])
    assert c["nees"] == pytest.approx(explicit, rel=1e-9)
    lo, hi = chi2.ppf([0.025, 0.975], 3 * N) / N
    assert c["n"] == N and c["band"] == pytest.approx([lo, hi], abs=1e-3)
    assert c["nees_mean"] == pytest.approx(explicit.mean(), abs=1e-3)
    assert c["consistent"] and lo <= c["nees_mean"] <= hi
    # 4x the covariance (scale x 4, floors x 2): NEES near 3/4; a quarter: near 12
    big = MatchCovarianceModel(scale=4 * TRUE.scale, floor_h_m=2 * TRUE.floor_h_m, floor_v_m=2 * TRUE.floor_v_m)
    small = MatchCovarianceModel(scale=TRUE.scale / 4, floor_h_m=TRUE.floor_h_m / 2,
                                 floor_v_m=TRUE.floor_v_m / 2)
    cb, cs = consistency(e, infos, big), consistency(e, infos, small)
    assert cb["nees_mean"] == pytest.approx(explicit.mean() / 4, abs=1e-3) and cb["nees_mean"] < lo
    assert cs["nees_mean"] == pytest.approx(explicit.mean() * 4, abs=1e-2) and cs["nees_mean"] > hi
    assert not cb["consistent"] and not cs["consistent"]
    # and the fitted model is consistent on its own data
    assert consistency(e, infos, fit(e, infos))["consistent"]


def test_bad_input():
    rng = np.random.default_rng(0)
    infos = _infos(rng, 12)
    e = rng.standard_normal((12, 3))
    with pytest.raises(ValueError, match="at least 10 matches"):
        fit(e[:9], infos[:9])
    with pytest.raises(ValueError, match=r"\(12, 3, 3\), one per error"):
        fit(e, infos[:11])
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        fit(e[:, :2], infos)
    bad = e.copy()
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite.*index 4"):
        consistency(bad, infos, TRUE)
    assert consistency(np.zeros((0, 3)), np.zeros((0, 3, 3)), TRUE) == {
        "n": 0, "nees_mean": None, "band": None, "consistent": None}
