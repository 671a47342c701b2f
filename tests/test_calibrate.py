"""`pgnss calibrate`: pooled fit over data sets, and a YAML fragment that run configs accept."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from pgnss_graph import calibrate as cal
from pgnss_graph.citymodel.calibration import MatchCovarianceModel
from pgnss_graph.config import RunConfig
from pgnss_graph.errors import PgnssError


def _synthetic(true: MatchCovarianceModel, n: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 3, 3))
    info = np.einsum("nij,nkj->nik", A, A) * 50.0 + np.eye(3) * 1.0
    C = true.covariance(info)
    L = np.linalg.cholesky(C)
    e = np.einsum("nij,nj->ni", L, rng.normal(size=(n, 3)))
    return {"err_enu_m": e, "info_map": info, "t_s": np.arange(n, dtype=float), "k": np.arange(n)}


def test_pooled_calibration_and_its_yaml_round_trip(monkeypatch, tmp_path):
    true = MatchCovarianceModel(scale=8.0, floor_h_m=0.9, floor_v_m=0.05)
    sets = {"a": _synthetic(true, 300, 1), "b": _synthetic(true, 300, 2)}
    seen = []

    def fake_collect(cfg, out_dir, progress=None, method=None):
        seen.append((cfg.run_name, out_dir))
        return sets[cfg.run_name]

    monkeypatch.setattr(cal, "collect_matches", fake_collect)
    cfgs = [RunConfig(name="a"), RunConfig(name="b")]
    res = cal.calibrate(cfgs, tmp_path)
    assert [s[0] for s in seen] == ["a", "b"] and seen[1][1] == tmp_path / "b"
    assert res.n_matches == 600
    assert res.after.floor_h_m == pytest.approx(0.9, rel=0.1)
    assert res.after.scale == pytest.approx(8.0, rel=0.35)
    lo, hi = res.consistency_after["band"]
    assert lo <= res.consistency_after["nees_mean"] <= hi
    # the fragment is a valid run configuration
    frag = yaml.safe_load(res.as_yaml("a b"))
    cfg = RunConfig.model_validate({"name": "x", **frag})
    assert cfg.fusion.covariance.floor_h_m == pytest.approx(res.after.floor_h_m, rel=1e-3)
    assert cfg.fusion.covariance.scale > 0


def test_too_few_matches_is_a_clear_error(monkeypatch, tmp_path):
    few = _synthetic(MatchCovarianceModel(), 5, 3)
    monkeypatch.setattr(cal, "collect_matches", lambda cfg, out_dir, progress=None, method=None: few)
    with pytest.raises(PgnssError, match="only 5 accepted matches"):
        cal.calibrate([RunConfig(name="a")], tmp_path)
