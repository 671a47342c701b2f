"""Pseudorange variance models: the SNR (C/N0) model by hand, and through the epochs the graph
and the UKF read, where it also makes the double differences' rover variance."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.gnss.time import gps_seconds
from pgnss_graph.gnss.weighting import MISSING_CN0_DBHZ, herrera_variance_factor, snr_variance_m2


def test_snr_variance_by_hand():
    v = snr_variance_m2(np.array([45.0, 35.0, 25.0, np.nan]), sigma_at_45dbhz_m=3.0, floor_m=0.5)
    # 10 dB less signal: ten times the thermal variance
    assert v == pytest.approx([0.25 + 9.0, 0.25 + 90.0, 0.25 + 900.0,
                               0.25 + 9.0 * 10 ** (-(MISSING_CN0_DBHZ - 45) / 10)])
    assert snr_variance_m2(np.array([55.0]), 2.0)[0] == pytest.approx(0.4)


def test_the_epochs_carry_the_chosen_model(tmp_path):
    """On a small simulated data set (with a base: the single differences' sigma too)."""
    from pgnss_graph import api
    from pgnss_graph.config import load_run_config
    from pgnss_graph.sim.scenario import load_scenario, scenario_to_yaml

    sc = load_scenario("short_test")
    sc.seed, sc.vehicle.duration_s, sc.lidar.enabled = 11, 15.0, False
    (tmp_path / "sc.yaml").write_text(scenario_to_yaml(sc))
    got = {}
    for model in ("herrera", "snr"):
        cfg = load_run_config("run_short_test.yaml")
        cfg.dataset.scenario = tmp_path / "sc.yaml"
        cfg.graph.pseudorange_variance = model
        cfg.graph.snr_floor_m = 0.7
        inputs = api.load_dataset(cfg).gnss()
        got[model] = [ev.epoch for ev in inputs.events]
    base = inputs.base
    t_base = gps_seconds(base.epoch_week, base.epoch_tow_s)
    n = 0
    for h, s in zip(got["herrera"], got["snr"]):
        assert np.array_equal(h.sat, s.sat) and np.array_equal(h.pr_m, s.pr_m)
        if not h.n:
            continue
        sigma0 = 3.0
        assert s.pr_sigma_m == pytest.approx(np.sqrt(snr_variance_m2(s.cn0_dbhz, sigma0, 0.7)))
        assert h.pr_sigma_m == pytest.approx(sigma0 * np.sqrt(herrera_variance_factor(h.el_rad, h.cn0_dbhz)))
        # the base's records take the model too (Shetty & Gao's eq. 21): their C/N0 by hand
        ok = np.isfinite(s.sd_sigma_m)
        base_s = s.sd_sigma_m[ok] ** 2 - s.pr_sigma_m[ok] ** 2
        j = np.searchsorted(t_base, s.t_s + 0.05, "right") - 1
        rec = {str(sat): k for k, sat in zip(np.nonzero(base.epoch == j)[0], base.sat[base.epoch == j])}
        cn0_b = np.array([base.cn0_dbhz[rec[str(sat)]] for sat in s.sat[ok]])
        assert base_s == pytest.approx(snr_variance_m2(cn0_b, sigma0, 0.7), rel=1e-9)
        assert np.array_equal(h.rate_sigma_m_s, s.rate_sigma_m_s)  # the Doppler keeps its scaling
        n += int(ok.sum())
    assert n > 100
