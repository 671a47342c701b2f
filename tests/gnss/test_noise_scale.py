"""The pseudorange sigmas' scale learnt from recent residuals at the prediction (``gnss.noise_scale``).

Constructed epochs (nine satellites, two constellations, exact ranges plus Gaussian noise of a
known sigma) stated with a sigma k times too large must give a scale of about 1 / k at the true
antenna, from the pseudoranges and from the single differences alike; a prediction's error can
only raise it; an NLOS signal the decisions missed in every epoch hardly moves the median; the
scale is clipped, is 1 until enough residuals were seen, and forgets epochs older than its window.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pgnss_graph.gnss.consistency import snapshot_consistency, snapshot_residuals
from pgnss_graph.gnss.noise_scale import NoiseScale, NoiseScaleSettings, scaled_epoch
from tests.estimators.test_ukf import FRAME, _epoch

TRUE_SIGMA_M = 0.5  # the constructed epochs' noise, pseudoranges and single differences
ANT_ENU_M = np.array([3.0, 4.0, 1.0])
ANT_ECEF_M = FRAME.to_ecef(ANT_ENU_M)


class _Keep:
    """Decisions that keep every signal as it is (an epoch without NLOS)."""

    def apply(self, ep):
        return ep


def _epochs(n: int, stated_m: float, seed: int = 3, reflected_m: float = 0.0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        ep = _epoch(ANT_ENU_M, k, rng, sd_sigma=TRUE_SIGMA_M, t_s=float(k), spp_sigma=2.0)
        ep = dataclasses.replace(ep, pr_sigma_m=np.full(ep.n, stated_m), sd_sigma_m=np.full(ep.n, stated_m),
                                 pr_m=ep.pr_m.copy(), sd_m=ep.sd_m.copy())
        if reflected_m:
            i = k % ep.n
            ep.pr_m[i] += reflected_m
            ep.sd_m[i] += reflected_m
        out.append(ep)
    return out


def _settings(**kw) -> NoiseScaleSettings:
    return NoiseScaleSettings(**{"enabled": True, "window_s": 100.0, "min_residuals": 30, "min_scale": 0.05,
                                 "max_scale": 4.0, **kw})


@pytest.mark.parametrize("single_differences", [False, True])
@pytest.mark.parametrize("stated_m", [2.0, 0.5, 1.0])
def test_scale_recovers_the_true_noise(stated_m, single_differences):
    ns = NoiseScale(_settings(), single_differences=single_differences)
    scales = [ns.update(ep, ANT_ECEF_M) for ep in _epochs(60, stated_m)]
    assert scales[0] == 1.0  # nine residuals are not enough to leave the model
    assert scales[-1] == pytest.approx(TRUE_SIGMA_M / stated_m, rel=0.15)


def test_residuals_are_the_fits_chi_square():
    """The squared residuals sum to the chi-square of snapshot_consistency, dof 9 - 3 - 2."""
    ep = _epochs(1, TRUE_SIGMA_M)[0]
    z, dof = snapshot_residuals(ep)
    ok, q, dof_c = snapshot_consistency(ep, 0.99, 1)
    assert dof == dof_c == 4 and z.shape == (9,)
    assert float(np.sum(z ** 2)) == pytest.approx(q, rel=1e-9)
    # fewer signals than unknowns + 1: nothing to fit
    keep = np.isin(np.arange(ep.n), [0, 1, 2, 5, 6])  # G 3, C 2
    few = dataclasses.replace(ep, pr_m=np.where(keep, ep.pr_m, np.nan))
    assert snapshot_residuals(few)[1] == 0 and snapshot_residuals(few)[0].size == 0


def test_a_missed_reflection_hardly_moves_the_scale():
    """One signal in nine 40 m off (80 stated sigmas) in every epoch: at the prediction it stays in
    its own residual, and the median moves by less than a fifth (the mean square by 20 times)."""
    clean = NoiseScale(_settings(), single_differences=True)
    dirty = NoiseScale(_settings(), single_differences=True)
    for ep, bad in zip(_epochs(60, 2.0), _epochs(60, 2.0, reflected_m=40.0)):
        a, b = clean.update(ep, ANT_ECEF_M), dirty.update(bad, ANT_ECEF_M)
    assert a == pytest.approx(0.25, rel=0.15)
    assert b == pytest.approx(a, rel=0.2)


def test_a_prediction_error_only_raises_the_scale():
    """At a prediction 1 m off (two noise sigmas) the scale is larger than at the truth."""
    at_truth, off = NoiseScale(_settings()), NoiseScale(_settings())
    wrong = FRAME.to_ecef(ANT_ENU_M + np.array([0.8, -0.6, 0.0]))
    for ep in _epochs(60, 2.0):
        a, b = at_truth.update(ep, ANT_ECEF_M), off.update(ep, wrong)
    assert a == pytest.approx(0.25, rel=0.15) and b > 1.2 * a


def test_clipped_disabled_and_windowed():
    eps = _epochs(60, 2.0)
    clipped = NoiseScale(_settings(min_scale=0.5))
    assert [clipped.update(ep, ANT_ECEF_M) for ep in eps][-1] == 0.5
    off = NoiseScale(NoiseScaleSettings(enabled=False))
    assert all(off.update(ep, ANT_ECEF_M) == 1.0 for ep in eps)
    # a window of 2 s holds three epochs (27 residuals): never enough for the 30 needed
    short = NoiseScale(_settings(window_s=2.0))
    assert all(short.update(ep, ANT_ECEF_M) == 1.0 for ep in eps)
    # the window forgets: after 30 epochs stated right the scale is back near 1
    ns = NoiseScale(_settings(window_s=20.0))
    late = [dataclasses.replace(ep, t_s=ep.t_s + 60.0) for ep in _epochs(30, TRUE_SIGMA_M, seed=5)]
    for ep in eps + late:
        s = ns.update(ep, ANT_ECEF_M)
    assert s == pytest.approx(1.0, rel=0.2)


def test_mean_square_takes_the_tails():
    """The mean square (the UKF's statistic) equals the median's scale on Gaussian residuals and
    is larger where one signal in nine is 40 m off."""
    from pgnss_graph.gnss.noise_scale import ScaleStatistic

    ms = _settings(statistic=ScaleStatistic.MEAN_SQUARE, max_scale=100.0)
    clean, dirty, med = NoiseScale(ms), NoiseScale(ms), NoiseScale(_settings(max_scale=100.0))
    for ep, bad in zip(_epochs(60, 2.0), _epochs(60, 2.0, reflected_m=40.0)):
        a, b, m = clean.update(ep, ANT_ECEF_M), dirty.update(bad, ANT_ECEF_M), med.update(bad, ANT_ECEF_M)
    assert a == pytest.approx(0.25, rel=0.15)
    assert m == pytest.approx(a, rel=0.2) and b > 10 * m


def test_causal_an_epochs_scale_ignores_later_epochs():
    eps = _epochs(40, 2.0)
    whole = NoiseScale(_settings())
    s_all = [whole.update(ep, ANT_ECEF_M) for ep in eps]
    cut = NoiseScale(_settings())
    s_cut = [cut.update(ep, ANT_ECEF_M) for ep in eps[:25]]
    assert s_cut == s_all[:25]


def test_decide_scales_the_receivers_noise_before_the_corrections():
    """The scale multiplies the receiver's sigmas; a decision's correction variance is added
    after it, unscaled; Doppler sigmas stay."""
    from pgnss_graph.gnss.epochs import correct_epoch

    class _Correct:
        def apply(self, ep):
            extra = np.zeros(ep.n)
            extra[2] = 9.0  # a corrected reflection, 3 m of model error
            return correct_epoch(ep, np.zeros(ep.n), extra)

    ns = NoiseScale(_settings(), single_differences=True)
    for ep in _epochs(59, 2.0):
        ns.decide(_Correct(), ep, ANT_ECEF_M)
    ep = _epochs(60, 2.0)[-1]
    used, s = ns.decide(_Correct(), ep, ANT_ECEF_M)
    assert 0.15 < s < 0.4
    np.testing.assert_allclose(np.delete(used.sd_sigma_m, 2), 2.0 * s)
    assert used.sd_sigma_m[2] == pytest.approx(np.sqrt((2.0 * s) ** 2 + 9.0))
    np.testing.assert_array_equal(used.rate_sigma_m_s, ep.rate_sigma_m_s)
    same = scaled_epoch(ep, 1.0)
    assert same is ep
