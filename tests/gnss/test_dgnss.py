"""Code-differential positioning on real rover/base pairs."""

import numpy as np
import pytest

from pgnss_graph.evaluation.metrics import evaluate
from pgnss_graph.evaluation.trajectory_io import Trajectory, read_trajectory
from pgnss_graph.gnss.pipeline import snapshot_from_files
from tests.conftest import data_path


def _stats(run, truth):
    sol = run.solution
    return evaluate(Trajectory(sol.week * 604800.0 + sol.tow_s, sol.pos_ecef_m, sol.available),
                    read_trajectory(truth))


@pytest.mark.realdata
def test_japan_short_baseline():
    d = data_path("japan-static-2024")
    base_pos = read_trajectory(d / "base_position.txt").pos_ecef_m[0]
    run = snapshot_from_files(d / "rover.obs", [d / "base.nav"], method="dgnss",
                              base_obs_path=d / "base.obs", base_pos_ecef_m=base_pos)
    s = _stats(run, d / "rover_position.txt")
    assert s.availability == 1.0 and s.h_mean_m <= 0.25
    assert (run.solution.status == "dgnss").all()


@pytest.mark.realdata
def test_gsi_rinex2_baseline_beats_single_point():
    d = data_path("gsi-static-2005")
    truth = "-3976219.5082,3382372.5671,3652512.9849"
    navs = [d / "07590920.05n", d / "30400920.05n"]
    dg = _stats(snapshot_from_files(d / "07590920.05o", navs, method="dgnss",
                                    base_obs_path=d / "30400920.05o"), truth)
    sp = _stats(snapshot_from_files(d / "07590920.05o", navs, method="wls"), truth)
    # The last five epochs have five satellites and GDOP > 30: rejected, as RTKLIB does (115/120).
    assert dg.availability >= 0.95 and dg.h_mean_m <= 0.5
    assert dg.h_mean_m < sp.h_mean_m


@pytest.mark.realdata
def test_klt_every_epoch_has_a_solution():
    d = data_path("hk-klt-20210610")
    run = snapshot_from_files(d / "20210610.klt1.ublox.f9p.obs", [d / "hksc1610.nav"],
                              method="dgnss", systems="GEC", base_obs_path=d / "hksc1610.obs")
    sol = run.solution
    assert sol.n_epochs == 205 and sol.available.all()
    assert np.isfinite(sol.pos_ecef_m).all()
    # RTKLIB's DGPS on the same data (no truth exists): agree at metre level.
    s = _stats(run, d / "peers" / "klt_dgps_demo5EX251.pos")
    assert s.h_mean_m < 3.0
