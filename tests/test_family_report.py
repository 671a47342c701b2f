"""The scenario family's report against explicit run folders (``analysis.family``)."""

from __future__ import annotations

import json

import pytest

from pgnss_graph.analysis.family import family_table, read_member
from pgnss_graph.errors import InputFileError


def _run(tmp_path, name, h, corrected, complete=True):
    d = tmp_path / name
    d.mkdir()
    m = {"dataset": f"family_{name}", "complete": complete,  # metrics.json names the data set
         "methods": {k: {"h_mean_m": v, "availability": 0.9} for k, v in h.items()},
         "nlos": {"precision": 0.9, "recall": 0.8},
         "nlos_epochs": {k: {"h_mean_m": v, "n_epochs": 40} for k, v in corrected.items()}}
    (d / "metrics.json").write_text(json.dumps(m))
    return d


GOOD = {"wls": 20.0, "wls_nc": 15.0, "fgo_batch": 2.0, "fgo_fixed_lag": 2.5, "fusion_batch": 1.0,
        "fusion_fixed_lag": 1.3, "fusion_fixed_lag_filter": 1.5, "ukf": 1.8, "ukf_smoothed": 1.2}


def test_a_member_that_meets_every_bound(tmp_path):
    r = read_member(_run(tmp_path, "a", GOOD, {"wls": 20.0, "wls_nc": 16.0}))
    assert r.wls_nc_ratio == pytest.approx(0.8) and r.n_corrected_epochs == 40
    assert all(r.checks.values())


def test_each_bound_can_fail(tmp_path):
    bad = dict(GOOD, fusion_batch=1.25, fusion_fixed_lag=1.45, fusion_fixed_lag_filter=2.0)
    r = read_member(_run(tmp_path, "b", bad, {"wls": 20.0, "wls_nc": 18.0}))
    assert r.checks == {"wls_nc <= 0.85 wls (corrected epochs)": False, "fusion_batch <= 1.2 m": False,
                        "fusion_fixed_lag <= 1.4 m": False, "fusion_batch < ukf": True,
                        "fusion_fixed_lag (zero delay) < ukf": False, "fusion_batch < ukf_smoothed": False}
    text = family_table([r])
    assert "| family_b |" in text and text.count("**missed**") == 5
    assert "| 1.80 (1.20) |" in text  # the UKF with its smoothing


def test_the_oracles_of_the_corrected_epochs_are_shown_against_wls(tmp_path):
    r = read_member(_run(tmp_path, "e", GOOD, {"wls": 20.0, "wls_nc": 18.0, "wls_exclude_true_nlos_oracle": 19.0,
                                               "wls_nc_true_excess_oracle": 10.0}))
    assert r.corrected_ratio("wls_exclude_true_nlos_oracle") == pytest.approx(0.95)
    assert r.corrected_ratio("wls_nc_true_excess_oracle") == pytest.approx(0.5)
    assert "| 0.95, 0.50 |" in family_table([r])
    # a run without them (a real drive, no per-signal truth): dashes, not zeros
    assert "| -, - |" in family_table([read_member(_run(tmp_path, "f", GOOD, {"wls": 20.0, "wls_nc": 18.0}))])


def test_missing_figures_are_not_passed_off(tmp_path):
    h = {k: v for k, v in GOOD.items() if k != "ukf"}
    r = read_member(_run(tmp_path, "c", h, {}))
    assert r.wls_nc_ratio is None and r.checks["wls_nc <= 0.85 wls (corrected epochs)"] is None
    assert r.checks["fusion_batch < ukf"] is None and r.checks["fusion_batch <= 1.2 m"] is True
    assert "| family_c |" in family_table([r])


def test_unfinished_runs_are_errors(tmp_path):
    with pytest.raises(InputFileError, match="did not finish"):
        read_member(tmp_path)
    with pytest.raises(InputFileError, match="incomplete"):
        read_member(_run(tmp_path, "d", GOOD, {}, complete=False))
