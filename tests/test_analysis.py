"""The notebooks' library helpers (``pgnss_graph.analysis``), checked on explicit constructions:
tables, the simulator's per-signal truth, correction errors, recomputed NLOS decisions and
threshold sweeps, detector combinations, figures; latency and paired comparisons, and the graph
variants (lag sweep, robust-kernel ablation) on constructed GNSS epochs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pgnss_graph import analysis as A
from pgnss_graph.estimators.batch import solve_batch
from pgnss_graph.estimators.settings import GraphSettings, PseudorangeMode
from pgnss_graph.evaluation.metrics import MatchedErrors
from pgnss_graph.evaluation.trajectory_io import Trajectory
from pgnss_graph.pipeline import MethodResult, _graph_result
from pgnss_graph.sim.synthetic_gnss import FRAME as SYN_FRAME
from pgnss_graph.sim.synthetic_gnss import LEVER_ARM_M, synthetic_epochs
from pgnss_graph.evaluation.nlos_metrics import nlos_scores, truth_labels
from pgnss_graph.frames import EnuFrame
from pgnss_graph.gnss.observables import CodeObservables
from pgnss_graph.perception.cn0_model import Cn0Envelope
from pgnss_graph.perception.run import EpochView, PerceptionResult
from pgnss_graph.perception.skyplot import TopEdges, nlos_flags

FRAME = EnuFrame.at_geodetic(np.deg2rad(22.3), np.deg2rad(114.17), 5.0)


def _co(epoch, sat, tow, cn0=None, status=None, sat_enu_dir=None):
    """Code observables with only what the helpers read filled in meaningfully."""
    epoch = np.asarray(epoch)
    n = epoch.size
    sat = np.asarray(sat, dtype="<U3")
    if sat_enu_dir is None:
        pos = np.full((n, 3), np.nan)
    else:  # satellites 2e7 m from the frame origin in the given ENU directions
        pos = FRAME.to_ecef(2e7 * np.asarray(sat_enu_dir, float))
    z = np.zeros(n)
    return CodeObservables(
        epoch=epoch, sat=sat, system=np.array([s[0] for s in sat]), signal=np.full(n, "C1C"),
        pr_m=np.full(n, 2.2e7), cn0_dbhz=np.asarray(cn0 if cn0 is not None else np.full(n, 45.0), float),
        doppler_hz=z, wavelength_m=np.full(n, 0.19), sat_pos_ecef_m=pos, sat_vel_ecef_m_s=np.zeros((n, 3)),
        sat_clk_s=z, sat_clk_drift_s_s=z, status=np.asarray(status if status is not None else np.zeros(n, int)),
        epoch_week=np.full(len(tow), 2300), epoch_tow_s=np.asarray(tow, float))


def _dir(az_deg, el_deg):
    az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
    return np.c_[np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)]


# --- tables -------------------------------------------------------------------------------


def test_comparison_table_sorts_formats_and_marks_missing_values():
    methods = {"wls": {"h_mean_m": 13.8, "h_rms_m": 16.3, "availability": 1.0, "runtime_s": 0.0078},
               "fusion_batch": {"h_mean_m": 0.9643, "h_rms_m": 0.99, "availability": 0.5, "runtime_s": 9.58},
               "broken": {"h_mean_m": None}}
    cols = (("h_mean_m", "H mean (m)", "{:.2f}"), ("h_rms_m", "H RMS (m)", "{:.2f}"),
            ("availability", "availability", "{:.1%}"))
    lines = A.comparison_table(methods, cols).splitlines()
    assert lines[0] == "| method | H mean (m) | H RMS (m) | availability |"
    assert lines[1] == "|---|---|---|---|"
    assert lines[2] == "| fusion_batch | 0.96 | 0.99 | 50.0% |"
    assert lines[3] == "| wls | 13.80 | 16.30 | 100.0% |"
    assert lines[4] == "| broken | – | – | – |"  # missing values last, as dashes
    unsorted = A.comparison_table(methods, cols, sort_by=None).splitlines()
    assert [r.split(" | ")[0] for r in unsorted[2:]] == ["| wls", "| fusion_batch", "| broken"]


def test_fusion_and_nlos_tables_show_the_blocks():
    fusion = {"pseudorange_mode": "double_difference",
              "odometry": {"frames_registered": 300, "relative_poses": 28, "epochs": 31, "distance_m": 174.5,
                           "drift_pct_of_distance": 2.619, "drift_h_pct_of_distance": 0.464,
                           "rel_trans_err_median_m": 0.1232, "rel_trans_err_p95_m": 0.2161},
              "matching": {"seconds_per_match": 0.13,
                           "fusion_batch": {"n_attempted": 29, "n_accepted": 26, "h_err_mean_m": 1.099,
                                            "h_err_p95_m": 1.653, "nees_mean": 2.75,
                                            "nees_band_95": [2.133, 4.012], "nees_consistent": True}}}
    t = A.fusion_table(fusion)
    assert "| odometry drift (% of distance, 3D / horizontal) | 2.62 / 0.46 |" in t
    assert "| fusion_batch: matches accepted / attempted | 26 / 29 |" in t
    assert "| fusion_batch: match NEES mean (95 % band) | 2.75 (2.13–4.01, consistent) |" in t
    n = A.nlos_scores_table({"LiDAR": {"precision": 0.9747, "recall": None, "n_flagged": 79, "n_true": 0,
                                       "n_evaluated": 317}})
    assert n.splitlines()[2] == "| LiDAR | 0.975 | – | 79 | 0 | 317 |"


def test_notebook_run_dir_uses_the_environment_or_a_fresh_temporary_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("PGNSS_NOTEBOOK_OUT", str(tmp_path / "nb"))
    assert A.notebook_run_dir("run") == tmp_path / "nb" / "run" and (tmp_path / "nb").is_dir()
    monkeypatch.delenv("PGNSS_NOTEBOOK_OUT")
    a, b = A.notebook_run_dir("run"), A.notebook_run_dir("run")
    assert a != b and a.parent.is_dir() and a.name == "run"
    for p in (a, b):
        p.parent.rmdir()


# --- truth and correction errors ----------------------------------------------------------


SAT_CSV = """gps_week,tow_s,sat,state,excess_m,cn0_dbhz
2300,200000.000,G01,los,0.000,45.0
2300,200000.000,G02,nlos_reflected,12.500,35.0
2300,200000.000,C05,nlos_diffuse,20.000,30.0
2300,200001.000,G01,los,0.000,44.0
2300,200001.000,G02,nlos_reflected,13.000,34.0
"""


@pytest.fixture
def sat_csv(tmp_path):
    p = tmp_path / "satellites.csv"
    p.write_text(SAT_CSV)
    return p


def test_signal_truth_matches_records_by_time_and_satellite(sat_csv):
    # epoch 1 has a satellite (C05) the simulator did not write: no truth row
    co = _co([0, 0, 0, 1, 1, 1], ["G01", "G02", "C05", "G01", "G02", "C05"], [200000.0, 200001.0004])
    t = A.signal_truth(sat_csv, co)
    assert t.state.tolist() == ["los", "nlos_reflected", "nlos_diffuse", "los", "nlos_reflected", ""]
    np.testing.assert_allclose(t.excess_m, [0.0, 12.5, 20.0, 0.0, 13.0, np.nan])
    np.testing.assert_allclose(t.cn0_dbhz[:2], [45.0, 35.0])
    # the NLOS labels agree with the evaluation module's
    assert t.nlos.tolist() == truth_labels(sat_csv, co).tolist() == [False, True, True, False, True, False]


def test_correction_errors_against_the_true_excess_path(sat_csv):
    co = _co([0, 0, 0, 1, 1, 1], ["G01", "G02", "C05", "G01", "G02", "C05"], [200000.0, 200001.0])
    action = np.array(["corrected", "corrected", "corrected", "los", "corrected", "excluded"])
    excess = np.array([3.0, 11.5, 26.0, 0.0, 13.0, 0.0])
    evaluated = np.array([True, True, True, True, True, False])
    perc = PerceptionResult(action, action != "los", excess, np.zeros(6), evaluated)
    ce = A.correction_errors(perc, sat_csv, co)
    assert ce.record.tolist() == [0, 1, 2, 4] and len(ce) == 4
    assert ce.sat.tolist() == ["G01", "G02", "C05", "G02"] and ce.epoch.tolist() == [0, 0, 0, 1]
    np.testing.assert_allclose(ce.error_m, [3.0, -1.0, 6.0, 0.0])
    s = ce.summary()
    assert s["all"]["n"] == 4
    assert s["all"]["mean_m"] == pytest.approx(2.0)
    assert s["all"]["median_m"] == pytest.approx(1.5)
    assert s["all"]["rms_m"] == pytest.approx(math.sqrt((9 + 1 + 36 + 0) / 4))
    assert s["all"]["median_abs_m"] == pytest.approx(2.0)
    assert s["all"]["within_1m"] == pytest.approx(0.5) and s["all"]["within_5m"] == pytest.approx(0.75)
    assert s["nlos_reflected"]["n"] == 2 and s["nlos_reflected"]["mean_m"] == pytest.approx(-0.5)
    assert s["nlos_diffuse"]["n"] == 1 and s["los"]["n"] == 1 and s["los"]["mean_m"] == pytest.approx(3.0)
    table = ce.summary_table()
    assert "| nlos_reflected | 2 | -0.50 | -0.50 | 0.71 | 0.50 | 100% | 100% |" in table
    # only the records above the mask by default: a correction of record 5 is left out
    perc.action[5] = "corrected"
    assert A.correction_errors(perc, sat_csv, co).record.tolist() == [0, 1, 2, 4]
    every = A.correction_errors(perc, sat_csv, co, evaluated_only=False)
    assert every.record.tolist() == [0, 1, 2, 4, 5] and np.isnan(every.error_m[-1])  # C05 has no truth row
    assert every.summary()["all"]["n"] == 4  # the NaN error is not counted
    # a state without corrections is reported empty, and left out of the table
    only_los = A.CorrectionErrors(*(x[:1] for x in (ce.record, ce.epoch, ce.sat, ce.state, ce.true_excess_m,
                                                     ce.est_excess_m)))
    assert only_los.summary()["nlos_diffuse"]["n"] == 0 and np.isnan(only_los.summary()["nlos_diffuse"]["rms_m"])
    assert "nlos_diffuse" not in only_los.summary_table()


# --- recomputed decisions and threshold sweeps ---------------------------------------------


def _wall_edges():
    """One wall north of the antenna, 10 m away, its top 10 m above the antenna, spanning
    azimuths -45..45 deg: the top edge is at 45 deg elevation straight north and
    atan(cos 40) = 37.46 deg at +-40 deg azimuth."""
    a = np.deg2rad
    return TopEdges(np.array([a(315.0)]), np.array([a(45.0)]), np.array([0.0]), np.array([10.0]), np.array([10.0]))


def _perceived():
    """Two epochs; epoch 0 sees the wall, epoch 1 has no walls; record 3 is not usable."""
    edges = _wall_edges()
    none = TopEdges(*(np.zeros(0) for _ in range(5)))
    sat = ["G01", "G02", "G03", "G04", "G05", "G06", "G07"]
    az = np.array([0.0, 0.0, 40.0, 0.0, 180.0, 0.0, 90.0])
    el = np.array([44.0, 46.0, 30.0, 20.0, 20.0, 10.0, 60.0])
    cn0 = np.array([35.0, 45.0, 44.0, 30.0, 30.0, 38.0, 46.0])
    status = np.array([0, 0, 0, 3, 0, 0, 0])
    co = _co([0, 0, 0, 0, 0, 1, 1], sat, [200000.0, 200001.0], cn0=cn0, status=status,
             sat_enu_dir=_dir(az, el))
    views = {0: EpochView(0.0, edges, co.sat[[0, 1, 2, 4]], np.deg2rad(az[[0, 1, 2, 4]]),
                          np.deg2rad(el[[0, 1, 2, 4]]), np.array(["corrected", "los", "excluded", "los"])),
             1: EpochView(1.0, none, co.sat[[5, 6]], np.deg2rad(az[[5, 6]]), np.deg2rad(el[[5, 6]]),
                          np.array(["los", "los"]))}
    perc = PerceptionResult(np.full(7, "los"), np.zeros(7, bool), np.zeros(7), np.zeros(7), np.ones(7, bool),
                            views=views)
    return co, perc, az, el, cn0


def test_detector_inputs_and_flags_follow_top_edges_and_the_cn0_deficit():
    co, perc, az, el, cn0 = _perceived()
    env = Cn0Envelope(np.array([45.0]), np.array([45.0]))  # LOS level 45 dB-Hz everywhere
    di = A.detector_inputs(perc, co, env)
    assert di.record.tolist() == [0, 1, 2, 4, 5, 6] and di.n_records == 7
    np.testing.assert_allclose(np.degrees(di.teb_el_rad[:3]), [45.0, 45.0, np.degrees(np.arctan(np.cos(np.deg2rad(40))))])
    assert np.all(di.teb_el_rad[3:] == -np.pi / 2)  # south of the wall, and an epoch without walls
    np.testing.assert_allclose(di.deficit_db, 45.0 - cn0[[0, 1, 2, 4, 5, 6]])
    # geometry: below the edge are G01 (44 < 45) and G03 (30 < 37.5); G02 is above it
    assert np.nonzero(di.flags(0.0, None))[0].tolist() == [0, 2]
    # C/N0 confirmation: G03 is only 1 dB below the LOS level
    assert np.nonzero(di.flags(0.0, 3.0))[0].tolist() == [0]
    assert np.nonzero(di.flags(0.0, 0.5))[0].tolist() == [0, 2]
    # a margin of -2 deg lifts the edge above G02 (46 < 47); +2 deg drops it below G01 (44 > 43)
    # but not G03 (30 < 35.5); +8 deg below both (30 > 29.5)
    assert np.nonzero(di.flags(-2.0, None))[0].tolist() == [0, 1, 2]
    assert np.nonzero(di.flags(2.0, None))[0].tolist() == [2]
    assert np.nonzero(di.flags(8.0, None))[0].tolist() == []
    # C/N0 alone: every perceived record with a deficit above the threshold
    assert np.nonzero(di.flags(None, 5.0))[0].tolist() == [0, 4, 5]
    # the same decision as the perception's own (skyplot.nlos_flags & deficit)
    for margin in (-3.0, 0.0, 2.5):
        v = perc.views[0]
        ref = nlos_flags(v.edges, v.az_rad, v.el_rad, margin) & (env.deficit_db(v.el_rad, cn0[[0, 1, 2, 4]]) > 3.0)
        assert di.flags(margin, 3.0)[[0, 1, 2, 4]].tolist() == ref.tolist()


def test_detector_inputs_reject_views_that_do_not_match_the_records():
    co, perc, *_ = _perceived()
    perc.views[1].sat = np.array(["G06", "G99"])
    with pytest.raises(ValueError, match="epoch 1"):
        A.detector_inputs(perc, co, Cn0Envelope(np.array([45.0]), np.array([45.0])))


def test_threshold_sweep_counts_precision_and_recall():
    co, perc, *_ = _perceived()
    di = A.detector_inputs(perc, co, Cn0Envelope(np.array([45.0]), np.array([45.0])))
    truth = np.array([True, True, False, True, True, False, False])  # G04 (record 3) is not perceived
    evaluated = np.array([True, True, True, True, True, True, False])  # G07 below the mask
    sw = A.threshold_sweep(di, truth, evaluated, [None, -2.0, 0.0, 8.0], [None, 3.0])
    assert sw.n_true == 4 and sw.n_evaluated == 6
    # margin -2, geometry only: flags G01 G02 G03 -> 2 of 3 true, 2 of 4 NLOS found
    assert sw.n_flagged[1, 0] == 3 and sw.true_positives[1, 0] == 2
    assert sw.precision[1, 0] == pytest.approx(2 / 3) and sw.recall[1, 0] == pytest.approx(0.5)
    # margin 0, deficit 3: G01 only
    assert sw.precision[2, 1] == 1.0 and sw.recall[2, 1] == pytest.approx(0.25)
    # C/N0 alone over 3 dB: G01 (10 dB), G05 (15), G06 (7) -> 2 of 3 true
    assert sw.n_flagged[0, 1] == 3 and sw.precision[0, 1] == pytest.approx(2 / 3)
    # C/N0 alone without a threshold flags every perceived record (deficit > -inf)
    assert sw.n_flagged[0, 0] == 5
    # the scores are nlos_scores' own
    for i, m in enumerate([None, -2.0, 0.0, 8.0]):
        for j, d in enumerate([None, 3.0]):
            ref = nlos_scores(di.flags(m, d), truth, evaluated)
            assert sw.n_flagged[i, j] == ref["n_flagged"] and sw.true_positives[i, j] == ref["true_positives"]
            assert (ref["precision"] is None and np.isnan(sw.precision[i, j])) or \
                sw.precision[i, j] == pytest.approx(ref["precision"], abs=1e-4)
    rows = sw.rows()
    assert len(rows) == 8 and rows[0]["margin_deg"] is None and rows[0]["cn0_deficit_db"] is None
    assert rows[5]["margin_deg"] == 0.0 and rows[5]["cn0_deficit_db"] == 3.0 and rows[5]["precision"] == 1.0
    assert sw.f1[2, 1] == pytest.approx(2 * 1.0 * 0.25 / 1.25)
    table = sw.table()
    assert "| C/N0 only |" in table and "| 0 | 0.500 / 0.250 | 1.000 / 0.250 |" in table


def test_miss_reasons_split_the_missed_nlos_signals():
    co, perc, *_ = _perceived()
    di = A.detector_inputs(perc, co, Cn0Envelope(np.array([45.0]), np.array([45.0])))
    # truly NLOS: G02 (above the edge), G03 (below it, 1 dB deficit), G04 (not perceived),
    # G05 (no wall at 180 deg), G06 (an epoch without walls); G01 is flagged
    truth = np.array([True, True, True, True, True, True, False])
    r = A.miss_reasons(di, truth, np.ones(7, bool), 0.0, 3.0)
    assert r == {"truly_nlos": 6, "missed": 5, "not_perceived": 1, "no_top_edge": 2, "above_top_edge": 1,
                 "cn0_not_confirming": 1}
    # C/N0 alone over 3 dB misses G02 (0 dB) and G03 (1 dB) only, besides the unperceived G04
    assert A.miss_reasons(di, truth, np.ones(7, bool), None, 3.0) == {
        "truly_nlos": 6, "missed": 3, "not_perceived": 1, "no_top_edge": 0, "above_top_edge": 0,
        "cn0_not_confirming": 2}


def test_threshold_sweep_without_flags_or_truth_gives_nan():
    co, perc, *_ = _perceived()
    di = A.detector_inputs(perc, co, Cn0Envelope(np.array([45.0]), np.array([45.0])))
    sw = A.threshold_sweep(di, np.zeros(7, bool), np.ones(7, bool), [90.0], [None])
    assert sw.n_flagged[0, 0] == 0 and np.isnan(sw.precision[0, 0]) and np.isnan(sw.recall[0, 0])


def test_cn0_envelope_from_first_pass_positions():
    """25 usable signals at 31 deg and 25 at 61 deg elevation (the 85th percentile per 5-deg bin,
    monotonic in elevation); unusable records and missing C/N0 are left out."""
    n = 25
    el = np.r_[np.full(n, 31.0), np.full(n, 61.0), [31.0, 31.0]]
    az = np.linspace(0, 350, el.size)
    cn0 = np.r_[np.linspace(30, 40, n), np.linspace(38, 48, n), [99.0, np.nan]]
    status = np.r_[np.zeros(2 * n, int), [3, 0]]
    co = _co(np.zeros(el.size, int), ["G01"] * el.size, [200000.0], cn0=cn0, status=status,
             sat_enu_dir=_dir(az, el))
    env = A.cn0_envelope(co, FRAME.origin_ecef_m[None, :])
    np.testing.assert_allclose(env.el_deg, [32.5, 62.5])
    np.testing.assert_allclose(env.cn0_dbhz, [np.percentile(cn0[:n], 85), np.percentile(cn0[n:2 * n], 85)])


def test_combined_scores_and_busiest_epochs():
    lidar = np.array([1, 0, 0, 1, 0], bool)
    city = np.array([1, 1, 0, 0, 1], bool)
    truth = np.array([1, 1, 0, 1, 0], bool)
    ev = np.array([1, 1, 1, 1, 0], bool)
    s = A.combined_scores(lidar, city, truth, ev)
    assert s["LiDAR top edges (+ C/N0)"]["precision"] == 1.0 and s["LiDAR top edges (+ C/N0)"]["recall"] == pytest.approx(2 / 3, abs=1e-4)
    assert s["city-model ray casting"]["n_flagged"] == 2  # record 4 is not evaluated
    assert s["both (AND)"]["true_positives"] == 1 and s["either (OR)"]["recall"] == 1.0
    co, perc, *_ = _perceived()
    perc.views[1].action = np.array(["excluded", "corrected"])
    perc.views[0].action = np.array(["corrected", "los", "los", "los"])
    assert A.busiest_epochs(perc, 1) == [1] and A.busiest_epochs(perc, 5) == [0, 1]


# --- figures ------------------------------------------------------------------------------


def test_figures_and_skyplots(tmp_path, sat_csv):
    co, perc, *_ = _perceived()
    di = A.detector_inputs(perc, co, Cn0Envelope(np.array([45.0]), np.array([45.0])))
    truth = np.array([True, True, False, True, True, False, False])
    sw = A.threshold_sweep(di, truth, np.ones(7, bool), [None, -2.0, 0.0, 8.0], [None, 3.0])
    fig = A.plot_threshold_sweep(sw, {"city model": {"precision": 0.6, "recall": 1.0}}, chosen=(0.0, 3.0))
    ax = fig.axes[0]
    assert ax.get_xlim() == (0, 1.02) and len(ax.get_legend().get_texts()) >= 4
    ce = A.CorrectionErrors(np.arange(3), np.zeros(3, int), np.array(["G01", "G02", "G03"]),
                            np.array(["nlos_reflected", "nlos_diffuse", "los"]), np.array([10.0, 20.0, 0.0]),
                            np.array([11.0, 5.0, 2.0]))
    fig2 = A.plot_correction_errors(ce)
    assert len(fig2.axes) == 2
    fig2.savefig(tmp_path / "ce.png")
    assert (tmp_path / "ce.png").stat().st_size > 5000
    paths = A.skyplots(perc, co, truth, tmp_path / "sky", [0, 1], "test")
    assert [p.name for p in paths] == ["skyplot_epoch0000.png", "skyplot_epoch0001.png"]
    assert all(p.stat().st_size > 5000 for p in paths)


# --- estimator comparisons: latency, paired errors, graph variants ------------------------


def test_latency_summary_table_and_paired_comparison():
    t = np.arange(4.0)
    online = MethodResult("online", t, np.zeros((4, 3)), np.ones(4, bool), 0.5,
                          latency_s=np.array([0.001, 0.002, np.nan, 0.004]))
    offline = MethodResult("offline", t, np.zeros((4, 3)), np.ones(4, bool), 0.1)
    s = A.latency_summary(online)
    assert s["n"] == 3 and s["p50_ms"] == pytest.approx(2.0) and s["max_ms"] == pytest.approx(4.0)
    assert A.latency_summary(offline)["n"] == 0 and math.isnan(A.latency_summary(offline)["p95_ms"])
    lines = A.latency_table({"online": online, "offline": offline}).splitlines()
    assert lines[2].startswith("| online | 2.0 |") and lines[2].endswith("| 0.50 | online |")
    assert lines[3] == "| offline | – | – | – | 0.10 | offline / snapshot |"
    # a: 1 m east on epochs 0-2, no solution at 3; b: 2, 3, 0.5, 4 m
    a = MatchedErrors(t, np.array([[1.0, 0, 0], [1, 0, 0], [1, 0, 0], [np.nan] * 3]),
                      np.array([True, True, True, False]))
    b = MatchedErrors(t, np.array([[2.0, 0, 0], [0, 3, 0], [0.5, 0, 0], [4, 0, 0]]), np.ones(4, bool))
    c = A.paired_comparison(a, b)
    assert c["n"] == 3 and c["a_mean_m"] == pytest.approx(1.0) and c["b_mean_m"] == pytest.approx(5.5 / 3)
    assert c["mean_diff_m"] == pytest.approx(2.5 / 3) and c["a_better_share"] == pytest.approx(2 / 3)
    late = A.paired_comparison(a, b, t_from_s=1.0)
    assert late["n"] == 2 and late["b_mean_m"] == pytest.approx(1.75)


@pytest.fixture(scope="module")
def graph_problem():
    """30 constructed epochs (1 m noise) with a 60 m NLOS-like delay on one satellite for 10 s."""
    eps, ant = synthetic_epochs(30, 1.0, seed=4)
    for k in range(10, 20):
        eps[k].pr_m[2] += 60.0
    truth = Trajectory(np.array([e.t_s for e in eps]), ant, np.ones(30, bool))
    return A.GraphInputs(eps, GraphSettings(marginals=False), SYN_FRAME, LEVER_ARM_M, ["G", "C"], truth)


def test_lag_sweep_tends_to_the_batch(graph_problem):
    gi = graph_problem
    sw = A.lag_sweep(gi, [2, 10, 40])
    assert [v.label for v in sw.fixed_lag] == ["lag 2 s", "lag 10 s", "lag 40 s"]
    assert [v.settings.lag_s for v in sw.fixed_lag] == [2.0, 10.0, 40.0]
    assert gi.settings.lag_s == 20.0  # the variants are copies
    b = sw.batch.stats
    assert b.availability == 1.0 and b.h_mean_m < 0.5
    # a window longer than the drive marginalises nothing: the smoothed output is the batch's
    assert abs(sw.fixed_lag[-1].stats.h_mean_m - b.h_mean_m) < 0.05
    for v in sw.fixed_lag:
        assert v.filter_stats is not None and v.filter_stats.h_mean_m >= v.stats.h_mean_m - 0.05
        assert v.latency["n"] == 30 and math.isfinite(v.latency["p95_ms"])
        assert v.result.filter_result.name == "fgo_fixed_lag_filter"
    lines = sw.table().splitlines()
    assert lines[0].startswith("| lag (s) | H mean (m) | H p95 (m) |") and len(lines) == 2 + 4
    assert lines[2].startswith("| 2 |") and lines[-1].startswith("| batch (∞) |")
    with pytest.raises(ValueError, match="truth"):
        A.lag_sweep(A.GraphInputs(gi.epochs, gi.settings, gi.frame, gi.lever_arm_m, gi.systems), [5])


def test_kernel_ablation_and_solve_graph(graph_problem):
    gi = graph_problem
    ab = A.kernel_ablation(gi, [("none", 1.0), ("huber", 1.345), ("cauchy", 2.0)])
    assert [v.label for v in ab] == ["none", "huber k=1.345", "cauchy k=2"]
    assert [v.settings.pseudorange_robust.kernel.value for v in ab] == ["none", "huber", "cauchy"]
    none, huber, cauchy = (v.stats.h_mean_m for v in ab)
    assert none > 3.0 > huber > cauchy  # the delayed satellite pulls the unprotected solution away
    # the run's settings are Cauchy k = 2 on the pseudoranges: the same solve as the default variant
    d = A.solve_graph(gi, "fgo_batch")
    np.testing.assert_allclose(d.result.ecef_m, ab[2].result.ecef_m, atol=1e-9)
    t = A.variants_table(ab).splitlines()
    assert t[0].startswith("| variant | H mean (m) |") and t[2].startswith("| none |") and len(t) == 5
    assert A.kernel_label("none", 3.0) == "none" and A.kernel_label("dcs", 1.0) == "dcs k=1"
    with pytest.raises(ValueError, match="method"):
        A.solve_graph(gi, "ukf")
    with pytest.raises(ValueError, match="factor"):
        A.kernel_ablation(gi, [("huber", 1.0)], factor="lidar_robust")


def test_estimate_from_result_keeps_the_poses():
    eps, _ = synthetic_epochs(20, 0.5, seed=5)
    est = solve_batch(eps, GraphSettings(marginals=False), SYN_FRAME, LEVER_ARM_M, ["G", "C"])
    r = _graph_result("x", est, PseudorangeMode.DOUBLE_DIFFERENCE, eps)  # no clock shift of the tags
    back = A._estimate_from_result(r, SYN_FRAME, LEVER_ARM_M)
    np.testing.assert_allclose(back.pos_enu_m, est.pos_enu_m, atol=1e-6)
    np.testing.assert_allclose(back.quat_xyzw, est.quat_xyzw)
    assert back.available.all() and np.abs(back.vel_enu_m_s - est.vel_enu_m_s).max() < 1.0


def test_comparison_figures(graph_problem):
    gi = graph_problem
    sw = A.lag_sweep(gi, [2, 40])
    fig = A.plot_lag_sweep(sw)
    assert len(fig.axes) == 2 and fig.axes[0].get_xlabel() == "lag (s)"
    ab = A.kernel_ablation(gi, [("none", 1.0), ("cauchy", 2.0)])
    fig = A.plot_kernel_ablation({"pseudorange": ab, "again": ab})
    assert len(fig.axes) == 2 and [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["none", "cauchy k=2"]
    fig = A.plot_latency({"fgo_fixed_lag": sw.fixed_lag[0].result, "fgo_batch": sw.batch.result},
                         ["fgo_fixed_lag", "fgo_batch"])
    assert len(fig.axes[0].get_lines()) == 1  # the batch has no per-epoch latency
