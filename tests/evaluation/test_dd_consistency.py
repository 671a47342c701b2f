"""Post-fit consistency of double differences: against explicit constructions (the dense DD
solution, the REML identity, draws from a known covariance) and on the real rover/base pair."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import null_space

from pgnss_graph.evaluation.dd_consistency import SdEpoch, fit_epoch, reml_loglik, summarise
from pgnss_graph.factors.double_difference import dd_covariance, dd_matrix
from pgnss_graph.gnss.constants import C_M_S
from pgnss_graph.gnss.geometry import geometric_range_m
from pgnss_graph.frames import geodetic_to_ecef

RX = np.asarray(geodetic_to_ecef(np.deg2rad(22.3), np.deg2rad(114.2), 10.0), float).reshape(3)


def _sky(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) satellites 20,200 km up around RX and their elevations (explicit construction)."""
    up = RX / np.linalg.norm(RX)
    east = np.cross([0.0, 0.0, 1.0], up)
    east /= np.linalg.norm(east)
    north = np.cross(up, east)
    el = rng.uniform(np.deg2rad(15), np.deg2rad(85), n)
    az = rng.uniform(0, 2 * np.pi, n)
    d = ((np.cos(el) * np.sin(az))[:, None] * east + (np.cos(el) * np.cos(az))[:, None] * north
         + np.sin(el)[:, None] * up)
    # range along d to the 26,560 km orbit radius
    b = d @ RX
    r = -b + np.sqrt(b**2 - RX @ RX + 26_560e3**2)
    return RX + r[:, None] * d, el


def _epoch(rng, n=10, systems="GGGGGCCCCC", var=None, stated=None, t=0.0) -> SdEpoch:
    sats, el = _sky(rng, n)
    clk = rng.normal(0, 1e-4, n)
    sysv = np.array(list(systems[:n]))
    var = np.full(n, 1.0) if var is None else var
    clocks = {"G": 12.3, "C": -40.0}
    rng_m, _ = geometric_range_m(sats, RX)
    sd = rng_m - C_M_S * clk + np.array([clocks[s] for s in sysv]) + rng.normal(0, np.sqrt(var))
    return SdEpoch(t, sd, var if stated is None else stated, sats, clk, sysv, el, rng.uniform(25, 50, n),
                   RX + rng.normal(0, 30.0, 3))


def test_sd_fit_is_the_dense_double_difference_solution():
    """Position and chi-square of the SD + clock solution equal an explicit DD solve with the
    dense covariance A R A^T per constellation."""
    rng = np.random.default_rng(1)
    var = rng.uniform(0.5, 20.0, 10)
    ep = _epoch(rng, var=var)
    fit = fit_epoch(ep)
    assert fit.ok and fit.dof == 10 - 3 - 2
    x = ep.x0_ecef_m.copy()
    groups = [np.nonzero(ep.system == s)[0] for s in ("C", "G")]
    for _ in range(10):
        rows, res, covs = [], [], []
        for idx in groups:
            ref = int(np.argmax(ep.el_rad[idx]))
            a = dd_matrix(idx.size, ref)
            rng_m, los = geometric_range_m(ep.sat_pos_ecef_m[idx], x)
            res.append(a @ (ep.sd_m[idx] - (rng_m - C_M_S * ep.sat_clk_s[idx])))
            rows.append(a @ -los)
            covs.append(dd_covariance(var[idx], np.zeros(idx.size), ref))
        H, r = np.vstack(rows), np.concatenate(res)
        Q = np.zeros((r.size, r.size))
        k = 0
        for c in covs:
            Q[k:k + len(c), k:k + len(c)] = c
            k += len(c)
        Qi = np.linalg.inv(Q)
        x += np.linalg.solve(H.T @ Qi @ H, H.T @ Qi @ r)
    assert np.linalg.norm(fit.pos_ecef_m - x) < 1e-5
    assert fit.t_stat == pytest.approx(float(r @ Qi @ r), rel=1e-7)


def test_reml_is_the_likelihood_of_the_residual_contrasts():
    """REML(R) - loglik(L r; L R L^T) does not depend on R (L: a basis of H's left null space)."""
    rng = np.random.default_rng(2)
    var = rng.uniform(0.5, 20.0, 10)
    ep = _epoch(rng, var=var)
    diffs = []
    for stated in (var, np.full(10, 4.0), var * np.linspace(0.2, 5.0, 10)):
        e = SdEpoch(**{**ep.__dict__, "var_m2": stated})
        fit = fit_epoch(e)
        rng_m, los = geometric_range_m(e.sat_pos_ecef_m, fit.pos_ecef_m)
        H = np.hstack([-los, (e.system[:, None] == np.array(["C", "G"])).astype(float)])
        L = null_space(H.T).T
        clk = {s: np.mean(e.sd_m[e.system == s] - (rng_m - C_M_S * e.sat_clk_s)[e.system == s]) for s in "CG"}
        r = e.sd_m - (rng_m - C_M_S * e.sat_clk_s)
        lr = L @ r  # the clocks drop out of the contrasts
        C = L @ np.diag(stated) @ L.T
        ll = -0.5 * (lr.size * np.log(2 * np.pi) + np.linalg.slogdet(C)[1] + lr @ np.linalg.solve(C, lr))
        assert np.isfinite(list(clk.values())).all()
        diffs.append(reml_loglik(fit, 1.0) - ll)
        # and a scale enters as it must
        assert reml_loglik(fit, 4.0) == pytest.approx(reml_loglik(fit, 1.0) - 0.5 * (fit.dof * np.log(4.0)
                                                                                   + fit.t_stat * (0.25 - 1.0)))
    assert np.ptp(diffs) < 1e-6


def test_right_variances_are_consistent_and_wrong_shapes_are_caught():
    """400 epochs of 14 satellites drawn from known variances (1-30 m^2 by C/N0): the right model gives T/dof near
    1, 5 % over the 95 % quantile and flat bins; one sigma for all (same mean) fails KS, REML and
    the C/N0 bins, even with its scale fitted."""
    rng = np.random.default_rng(3)
    right, flat = [], []
    for i in range(400):
        ep = _epoch(rng, n=14, systems="GGGGGGGCCCCCCC", t=float(i))
        true_var = 1.0 + 29.0 * (50.0 - ep.cn0_dbhz) / 25.0
        rng_m, _ = geometric_range_m(ep.sat_pos_ecef_m, RX)
        clocks = np.where(ep.system == "G", 12.3, -40.0)
        sd = rng_m - C_M_S * ep.sat_clk_s + clocks + rng.normal(0, np.sqrt(true_var))
        right.append(fit_epoch(SdEpoch(**{**ep.__dict__, "sd_m": sd, "var_m2": 2.0 * true_var})))
        flat.append(fit_epoch(SdEpoch(**{**ep.__dict__, "sd_m": sd, "var_m2": np.full(14, 15.5)})))
    cal = np.arange(400) < 200
    a, b = summarise("right", right, cal), summarise("flat", flat, cal)
    assert a.scale == pytest.approx(np.sqrt(0.5), rel=0.08)  # the stated variances were twice too big
    assert 0.85 < a.mean_t_dof < 1.15 and 0.01 < a.exceed_95 < 0.10 and a.ks < 0.1
    assert a.bin_spread_cn0 < 1.4
    # measured: REML -2.999 against -3.062 per dof, KS 0.039 against 0.095, spread 1.22 against 2.86
    assert b.reml_per_dof < a.reml_per_dof - 0.03
    assert b.ks > a.ks and b.bin_spread_cn0 > 2.0
    # the flat model's low-C/N0 residuals are too big for it, its high ones too small
    assert b.w2_by_cn0[0][2] > 1.2 and b.w2_by_cn0[-1][2] < 0.7


def test_too_few_satellites_is_unavailable_not_nan():
    rng = np.random.default_rng(4)
    ep = _epoch(rng, n=5, systems="GGGCC")  # 5 SDs, 3 + 2 unknowns: no redundancy
    assert not fit_epoch(ep).ok
    with pytest.raises(ValueError, match="usable calibration and held-out"):
        summarise("x", [fit_epoch(ep)] * 4, np.array([True, True, False, False]))


@pytest.mark.realdata
def test_real_double_differences_klt():
    """Both models on the real F9P / HKSC pair (205 epochs, no truth needed)."""
    from pgnss_graph.analysis.dd_covariance import consistency_table, dd_consistency
    from pgnss_graph.config import load_run_config
    from tests.conftest import data_path

    data_path("hk-klt-20210610")
    from pathlib import Path

    cfg = load_run_config(Path(__file__).parents[2] / "configs" / "hk_klt_20210610.yaml")
    by_split = dd_consistency(cfg, splits=("first", "alternate"))
    for split, rows in by_split.items():
        assert [s.model for s in rows] == ["herrera", "snr"]
        for s in rows:
            assert s.n_calibration > 80 and s.n_heldout > 80
            assert np.isfinite([s.scale, s.mean_t_dof, s.ks, s.reml_per_dof]).all()
        print(split, consistency_table(rows), sep="\n")


@pytest.mark.realdata
def test_herrera_fits_the_short_real_baseline_better():
    """1 m static baseline (noise and multipath only): Herrera's elevation + C/N0 model has the
    higher held-out likelihood whichever half calibrates (measured: -0.80 against -0.88 and
    -0.72 against -0.79 per degree of freedom)."""
    from pathlib import Path

    from pgnss_graph.analysis.dd_covariance import dd_consistency
    from pgnss_graph.config import load_run_config
    from tests.conftest import data_path

    data_path("japan-static-2024")
    cfg = load_run_config(Path(__file__).parents[2] / "configs" / "japan_static_2024.yaml")
    for split, (h, s) in dd_consistency(cfg, splits=("first", "last")).items():
        assert (h.model, s.model) == ("herrera", "snr")
        assert h.reml_per_dof > s.reml_per_dof + 0.03, split
        assert 0.7 < h.mean_t_dof < 1.4 and 0.7 < s.mean_t_dof < 1.4  # the scale carries over on a static site


def test_a_data_set_without_redundant_epochs_is_one_clear_error(monkeypatch):
    """Every epoch with too few single differences: a PgnssError naming the data set, not a
    ValueError from deep inside."""
    from pgnss_graph.analysis import dd_covariance
    from pgnss_graph.config import RunConfig
    from pgnss_graph.errors import PgnssError

    rng = np.random.default_rng(5)
    eps = [_epoch(rng, n=5, systems="GGGCC", t=float(i)) for i in range(10)]
    monkeypatch.setattr(dd_covariance, "sd_epochs", lambda cfg: eps)
    cfg = RunConfig.model_validate({"name": "tiny_base", "methods": []})
    with pytest.raises(PgnssError, match=r"tiny_base: herrera model, first split: .*0 of 10 epochs"):
        dd_covariance.dd_consistency(cfg, models=("herrera",))
