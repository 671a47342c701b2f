"""Errors inside and outside a city model's coverage (truth within 30 m of a modelled building)."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.citymodel.footprints import Footprint, rectangle
from pgnss_graph.evaluation.coverage import near_buildings
from tests.conftest import data_path


def test_near_buildings_against_explicit_distances():
    fp = Footprint(rectangle(0.0, 0.0, 20.0, 10.0), 0.0, 30.0, ident="box")  # x in [-10, 10], y in [-5, 5]
    pts = np.array([[0.0, 0.0],        # inside
                    [39.9, 0.0],       # 29.9 m east of the east wall
                    [40.1, 0.0],       # 30.1 m
                    [10.0 + 21.0, 5.0 + 21.0],  # 29.7 m from the corner
                    [10.0 + 22.0, 5.0 + 22.0],  # 31.1 m from the corner
                    [np.nan, 0.0]])
    assert near_buildings(pts, [fp], 30.0).tolist() == [True, True, False, True, False, False]
    assert not near_buildings(pts, [], 30.0).any()


@pytest.mark.realdata
def test_tst_drive_share_inside_the_kml_coverage(tmp_path):
    """PROVENANCE (measured independently): 319 of the 787 truth epochs (40.5 %) lie within 30 m
    of a modelled building."""
    import pgnss_graph as pg
    from pgnss_graph.config import RunConfig

    d = data_path("hk-tst-20210517")
    cfg = RunConfig.model_validate({
        "name": "tst21", "methods": ["wls"], "plots": False,
        "dataset": {"kind": "rinex", "rover_obs": str(d / "20210517.light-urban.tste.ublox.m8t.GC.obs"),
                    "nav": [str(d / "hksc137c.nav")], "systems": "GC",
                    "truth": str(d / "groundTruth_TST20210517.csv"),
                    "city_model": str(d / "demo_HK_TST_fix.kml"), "enu_origin": [22.2990, 114.1780, 1.0]}})
    r = pg.run(cfg, tmp_path / "run")
    cov = r.metrics["city_model_coverage"]
    assert cov["share_inside"] == pytest.approx(319 / 787, abs=0.005)
    a, b = cov["inside"]["wls"], cov["outside"]["wls"]
    assert a["n_epochs"] + b["n_epochs"] == 787
    assert a["h_mean_m"] > 0 and b["h_mean_m"] > 0
    assert "Inside and outside the city model's coverage" in (tmp_path / "run" / "report.md").read_text()
