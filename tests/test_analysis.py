"""The notebooks' library helpers (``pgnss_graph.analysis``), checked on explicit constructions:
tables, the simulator's per-signal truth, correction errors, the LiDAR decisions recomputed from
a navigator's records and their threshold sweeps, detector combinations, skyplots and figures;
latency, paired comparisons and match counts on constructed trajectories; and the variants (lag
sweep, robust kernels online and in the batch) on a navigator fed constructed GNSS epochs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import pgnss_graph as pg
from pgnss_graph import analysis as A
from pgnss_graph.estimators.settings import GraphSettings
from pgnss_graph.evaluation.metrics import MatchedErrors
from pgnss_graph.evaluation.nlos_metrics import nlos_scores, truth_labels
from pgnss_graph.frames import EnuFrame
from pgnss_graph.gnss.observables import CodeObservables
from pgnss_graph.navigation.events import GnssEvent
from pgnss_graph.navigation.navigator import EpochRecord, Navigator
from pgnss_graph.navigation.nlos import EpochDecisions, RecordDecisions, decisions_per_record
from pgnss_graph.navigation.settings import NavigatorSettings
from pgnss_graph.perception.skyplot import TopEdges, nlos_flags
from pgnss_graph.platform import Platform
from pgnss_graph.sim.synthetic_gnss import FRAME as SYN_FRAME
from pgnss_graph.sim.synthetic_gnss import LEVER_ARM_M, synthetic_epochs
from pgnss_graph.trajectory import Trajectory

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


def _record_decisions(action, excess, evaluated) -> RecordDecisions:
    n = len(action)
    z = np.zeros(n, bool)
    action = np.asarray(action, dtype="<U13")
    return RecordDecisions(action, action != "los", z.copy(), z.copy(), z.copy(), np.asarray(excess, float),
                           np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.asarray(evaluated, bool))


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
    assert A.format_value(float("nan"), "{:.2f}") == "–" and A.format_value(np.float64(1.5), "{:.1f}") == "1.5"


def test_fusion_and_nlos_tables_show_the_blocks():
    fusion = {"pseudorange_mode": "double_difference", "city_model_nlos": "all",
              "odometry": {"frames_registered": 300, "relative_poses": 28, "epochs": 31, "distance_m": 174.5,
                           "drift_pct_of_distance": 2.619, "drift_h_pct_of_distance": 0.464,
                           "rel_trans_err_median_m": 0.1232, "rel_trans_err_p95_m": 0.2161},
              "matching": {"seconds_per_match": 0.13,
                           "fusion_batch": {"n_attempted": 29, "n_accepted": 26, "h_err_mean_m": 1.099,
                                            "h_err_p95_m": 1.653, "nees_mean": 2.75,
                                            "nees_band_95": [2.133, 4.012], "nees_consistent": True},
                           "ukf": {"n_attempted": 29, "n_accepted": 20, "nees_mean": None, "nees_band_95": None}}}
    t = A.fusion_table(fusion)
    assert "| odometry drift (% of distance, 3D / horizontal) | 2.62 / 0.46 |" in t
    assert "| city-model NLOS elimination (fusion.city_model_nlos) | all |" in t
    assert "| fusion_batch: matches accepted / attempted | 26 / 29 |" in t
    assert "| fusion_batch: match NEES mean (95 % band) | 2.75 (2.13–4.01, consistent) |" in t
    assert "| ukf: match NEES mean (95 % band) | – |" in t and "| ukf: match H error mean / p95 (m) | – / – |" in t
    n = A.nlos_scores_table({"LiDAR": {"precision": 0.9747, "recall": None, "n_flagged": 79, "n_true": 0,
                                       "n_evaluated": 317}})
    assert n.splitlines()[2] == "| LiDAR | 0.975 | – | 79 | 0 | 317 |"


def test_method_notes_say_what_is_causal_and_what_looks_ahead():
    notes = A.METHOD_NOTES
    assert set(notes) == {"ls", "wls", "dgnss", "wls_nc", "fgo_batch_raw", "fgo_batch", "fgo_fixed_lag",
                          "fgo_fixed_lag_filter", "fusion_fixed_lag", "fusion_fixed_lag_filter", "fusion_batch",
                          "ukf", "ukf_smoothed"}
    for name in ("fgo_batch", "fgo_batch_raw", "fusion_batch", "ukf_smoothed"):
        assert "looks ahead" in notes[name], name
    for name in ("fgo_fixed_lag", "fusion_fixed_lag", "ukf", "wls_nc"):
        assert "causal" in notes[name] and "looks ahead" not in notes[name], name
    assert "uncorrected" in notes["fgo_batch_raw"] and "fgo_fixed_lag" in notes["wls_nc"]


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
    # the NLOS labels agree with the evaluation module's (re-exported by the package)
    assert A.truth_labels is truth_labels
    assert t.nlos.tolist() == truth_labels(sat_csv, co).tolist() == [False, True, True, False, True, False]


def test_correction_errors_against_the_true_excess_path(sat_csv):
    co = _co([0, 0, 0, 1, 1, 1], ["G01", "G02", "C05", "G01", "G02", "C05"], [200000.0, 200001.0])
    action = ["corrected", "corrected", "corrected", "los", "corrected", "excluded"]
    excess = [3.0, 11.5, 26.0, 0.0, 13.0, 0.0]
    dec = _record_decisions(action, excess, [True, True, True, True, True, False])  # record 5 not decided
    ce = A.correction_errors(dec, sat_csv, co)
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
    # only the decided records by default: a correction of record 5 is left out
    dec.action[5] = "corrected"
    assert A.correction_errors(dec, sat_csv, co).record.tolist() == [0, 1, 2, 4]
    every = A.correction_errors(dec, sat_csv, co, evaluated_only=False)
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


SATS = ["G01", "G02", "G03", "G04", "G05", "G06", "G07"]
AZ = np.array([0.0, 0.0, 40.0, 0.0, 180.0, 0.0, 90.0])
EL = np.array([44.0, 46.0, 30.0, 20.0, 20.0, 10.0, 60.0])
CN0 = np.array([35.0, 45.0, 44.0, 30.0, 30.0, 38.0, 46.0])
DEFICIT = 45.0 - CN0  # a LOS envelope at 45 dB-Hz everywhere


def _decisions(rec, edges, action, margin=0.0, threshold=3.0):
    rec = np.asarray(rec)
    az, el = np.deg2rad(AZ[rec]), np.deg2rad(EL[rec])
    under = nlos_flags(edges, az, el, margin) if len(edges) else np.zeros(rec.size, bool)
    n = rec.size
    return EpochDecisions(np.array(SATS)[rec], rec, az, el, np.asarray(action, dtype="<U13"), np.zeros(n),
                          np.zeros(n), under.copy(), under.copy(), np.zeros(n, bool),
                          under & (DEFICIT[rec] > threshold), DEFICIT[rec], edges)


def _decided():
    """A navigator's records: epoch 0 sees the wall, epoch 1 no fresh walls (empty top edges),
    epoch 2 before any decision; record 3 (G04, not usable) was never decided."""
    none = TopEdges(*(np.zeros(0) for _ in range(5)))
    co = _co([0, 0, 0, 0, 0, 1, 1], SATS, [200000.0, 200001.0, 200002.0], cn0=CN0, status=[0, 0, 0, 3, 0, 0, 0])
    d0 = _decisions([0, 1, 2, 4], _wall_edges(), ["corrected", "los", "excluded", "los"])
    records = [EpochRecord(0, 0, None, None, d0, None, None, None, None),
               EpochRecord(1, 1, None, None, _decisions([5, 6], none, ["los", "los"]), None, None, None, None),
               EpochRecord(2, None, None, None, None, None, None, None, None)]
    return co, records


def test_detector_inputs_and_flags_follow_top_edges_and_the_cn0_deficit():
    co, records = _decided()
    di = A.detector_inputs(records, co)
    assert di.record.tolist() == [0, 1, 2, 4, 5, 6] and di.n_records == 7 and di.epoch.tolist() == [0, 0, 0, 0, 1, 1]
    at_40 = np.degrees(np.arctan(np.cos(np.deg2rad(40))))
    np.testing.assert_allclose(np.degrees(di.teb_el_rad[:3]), [45.0, 45.0, at_40])
    assert np.all(di.teb_el_rad[3:] == A.NO_EDGE_RAD)  # south of the wall, and an epoch without walls
    np.testing.assert_allclose(di.deficit_db, DEFICIT[[0, 1, 2, 4, 5, 6]])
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
    # C/N0 alone: every decided record with a deficit above the threshold (G04 was not decided)
    assert np.nonzero(di.flags(None, 5.0))[0].tolist() == [0, 4, 5]
    # with the thresholds the decisions were made with, the recomputation is the decisions' own
    assert di.flags(0.0, 3.0).tolist() == decisions_per_record(records, 7).nlos.tolist()
    for margin in (-3.0, 0.0, 2.5):  # decisions made with other margins: recomputed with those
        d = _decisions([0, 1, 2, 4], _wall_edges(), ["los"] * 4, margin)
        recs = [EpochRecord(0, 0, None, None, d, None, None, None, None)]
        assert di.flags(margin, 3.0).tolist() == decisions_per_record(recs, 7).nlos.tolist()


def test_detector_inputs_reject_decisions_that_do_not_match_the_records():
    co, records = _decided()
    records[1].decisions.sat = np.array(["G06", "G99"])
    with pytest.raises(ValueError, match="epoch 1"):
        A.detector_inputs(records, co)
    co, records = _decided()
    records[1].decisions.rec_index = np.array([5, 7])  # beyond the 7 records
    with pytest.raises(ValueError, match="epoch 1"):
        A.detector_inputs(records, co)


def test_threshold_sweep_counts_precision_and_recall():
    co, records = _decided()
    di = A.detector_inputs(records, co)
    truth = np.array([True, True, False, True, True, False, False])  # G04 (record 3) is not decided
    evaluated = np.array([True, True, True, True, True, True, False])  # G07 left out
    sw = A.threshold_sweep(di, truth, evaluated, [None, -2.0, 0.0, 8.0], [None, 3.0])
    assert sw.n_true == 4 and sw.n_evaluated == 6
    # margin -2, geometry only: flags G01 G02 G03 -> 2 of 3 true, 2 of 4 NLOS found
    assert sw.n_flagged[1, 0] == 3 and sw.true_positives[1, 0] == 2
    assert sw.precision[1, 0] == pytest.approx(2 / 3) and sw.recall[1, 0] == pytest.approx(0.5)
    # margin 0, deficit 3: G01 only
    assert sw.precision[2, 1] == 1.0 and sw.recall[2, 1] == pytest.approx(0.25)
    assert sw.index(0.0, 3.0) == (2, 1) and sw.index(None, None) == (0, 0)
    with pytest.raises(ValueError, match="grid"):
        sw.index(1.0, 3.0)
    # C/N0 alone over 3 dB: G01 (10 dB), G05 (15), G06 (7) -> 2 of 3 true
    assert sw.n_flagged[0, 1] == 3 and sw.precision[0, 1] == pytest.approx(2 / 3)
    # C/N0 alone without a threshold flags every decided record (deficit > -inf)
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
    co, records = _decided()
    di = A.detector_inputs(records, co)
    # truly NLOS: G02 (above the edge), G03 (below it, 1 dB deficit), G04 (not decided),
    # G05 (no wall at 180 deg), G06 (an epoch without walls); G01 is flagged
    truth = np.array([True, True, True, True, True, True, False])
    r = A.miss_reasons(di, truth, np.ones(7, bool), 0.0, 3.0)
    assert r == {"truly_nlos": 6, "missed": 5, "not_decided": 1, "no_top_edge": 2, "above_top_edge": 1,
                 "cn0_not_confirming": 1}
    # C/N0 alone over 3 dB misses G02 (0 dB) and G03 (1 dB) only, besides the undecided G04
    assert A.miss_reasons(di, truth, np.ones(7, bool), None, 3.0) == {
        "truly_nlos": 6, "missed": 3, "not_decided": 1, "no_top_edge": 0, "above_top_edge": 0,
        "cn0_not_confirming": 2}


def test_threshold_sweep_without_flags_or_truth_gives_nan():
    co, records = _decided()
    di = A.detector_inputs(records, co)
    sw = A.threshold_sweep(di, np.zeros(7, bool), np.ones(7, bool), [90.0], [None])
    assert sw.n_flagged[0, 0] == 0 and np.isnan(sw.precision[0, 0]) and np.isnan(sw.recall[0, 0])
    empty = A.detector_inputs([], co)
    assert empty.record.size == 0 and not empty.flags(0.0, None).any()


def test_combined_scores_flag_agreement_and_busiest_epochs():
    lidar = np.array([1, 0, 0, 1, 0], bool)
    city = np.array([1, 1, 0, 0, 1], bool)
    truth = np.array([1, 1, 0, 1, 0], bool)
    ev = np.array([1, 1, 1, 1, 0], bool)
    s = A.combined_scores(lidar, city, truth, ev)
    lid = s["LiDAR top edges (+ C/N0)"]
    assert lid["precision"] == 1.0 and lid["recall"] == pytest.approx(2 / 3, abs=1e-4)
    assert s["city-model ray casting"]["n_flagged"] == 2  # record 4 is not evaluated
    assert s["both (AND)"]["true_positives"] == 1 and s["either (OR)"]["recall"] == 1.0
    assert A.flag_agreement(lidar, city, ev) == {"n": 4, "agree": 2, "share": 0.5, "only_a": 1, "only_b": 1}
    assert math.isnan(A.flag_agreement(lidar, city, np.zeros(5, bool))["share"])
    co, records = _decided()
    records[1].decisions.action = np.array(["excluded", "corrected"])
    records[0].decisions.action = np.array(["corrected", "los", "los", "los"])
    assert A.busiest_epochs(records, 1) == [1] and A.busiest_epochs(records, 5) == [0, 1]


# --- figures and skyplots -------------------------------------------------------------------


def test_nlos_figures_and_skyplots(tmp_path):
    co, records = _decided()
    di = A.detector_inputs(records, co)
    truth = np.array([True, True, False, True, True, False, False])
    sw = A.threshold_sweep(di, truth, np.ones(7, bool), [None, -2.0, 0.0, 8.0], [None, 3.0])
    fig = A.plot_threshold_sweep(sw, {"city model": {"precision": 0.6, "recall": 1.0}}, chosen=(0.0, 3.0))
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert ax.get_xlim() == (0, 1.02) and "configured thresholds" in labels and "city model" in labels
    ce = A.CorrectionErrors(np.arange(3), np.zeros(3, int), np.array(["G01", "G02", "G03"]),
                            np.array(["nlos_reflected", "nlos_diffuse", "los"]), np.array([10.0, 20.0, 0.0]),
                            np.array([11.0, 5.0, 2.0]))
    fig2 = A.plot_correction_errors(ce)
    assert len(fig2.axes) == 2
    fig2.savefig(tmp_path / "ce.png")
    assert (tmp_path / "ce.png").stat().st_size > 5000
    paths = A.skyplots(records, truth, tmp_path / "sky", [0, 1], "test")
    assert [p.name for p in paths] == ["skyplot_epoch0000.png", "skyplot_epoch0001.png"]
    assert all(p.stat().st_size > 5000 for p in paths)
    with pytest.raises(ValueError, match="epoch 2"):
        A.skyplots(records, truth, tmp_path / "sky", [2])


# --- estimator comparisons: latency, paired errors, match counts ----------------------------


def test_latency_summary_table_and_kinds():
    t = np.arange(4.0)
    online = Trajectory(t, np.zeros((4, 3)), np.ones(4, bool), source="online",
                        latency_s=np.array([0.001, 0.002, np.nan, 0.004]), runtime_s=0.5)
    snapshot = Trajectory(t, np.zeros((4, 3)), np.ones(4, bool), source="wls", runtime_s=0.1)
    batch = Trajectory(t, np.zeros((4, 3)), np.ones(4, bool), source="batch", runtime_s=2.0,
                       info={"looks_ahead": True})
    s = A.latency_summary(online)
    assert s["n"] == 3 and s["p50_ms"] == pytest.approx(2.0) and s["max_ms"] == pytest.approx(4.0)
    assert A.latency_summary(snapshot)["n"] == 0 and math.isnan(A.latency_summary(snapshot)["p95_ms"])
    assert [A.kind_of(x) for x in (online, snapshot, batch)] == ["online", "snapshot", "offline (looks ahead)"]
    lines = A.latency_table({"online": online, "wls": snapshot, "batch": batch}).splitlines()
    assert lines[2].startswith("| online | 2.0 |") and lines[2].endswith("| 0.50 | online |")
    assert lines[3] == "| wls | – | – | – | 0.10 | snapshot |"
    assert lines[4] == "| batch | – | – | – | 2.00 | offline (looks ahead) |"


def test_method_metrics_and_paired_comparison():
    eps, ant = synthetic_epochs(10, 0.0, seed=1)
    t = np.array([e.t_s for e in eps])
    truth = Trajectory(t, ant, np.ones(10, bool))
    east = SYN_FRAME.to_ecef(SYN_FRAME.to_enu(ant) + [1.0, 0.0, 0.0])  # 1 m east everywhere
    avail = np.r_[np.ones(8, bool), False, False]
    est = Trajectory(t, np.where(avail[:, None], east, np.nan), avail, source="x", runtime_s=0.25,
                     latency_s=np.full(10, 0.01))
    m = A.method_metrics({"x": est, "truth": truth}, truth)
    assert m["x"]["h_mean_m"] == pytest.approx(1.0, abs=1e-3) and m["x"]["availability"] == pytest.approx(0.8)
    assert m["x"]["runtime_s"] == 0.25 and m["x"]["epoch_latency_p95_ms"] == pytest.approx(10.0)
    assert m["x"]["online"] and m["truth"]["h_max_m"] == pytest.approx(0.0, abs=1e-6)
    assert m["truth"]["epoch_latency_p95_ms"] is None
    assert A.comparison_table(m).splitlines()[2].startswith("| truth | 0.00 |")
    # a: 1 m east on epochs 0-2, no solution at 3; b: 2, 3, 0.5, 4 m
    tt = np.arange(4.0)
    a = MatchedErrors(tt, np.array([[1.0, 0, 0], [1, 0, 0], [1, 0, 0], [np.nan] * 3]),
                      np.array([True, True, True, False]))
    b = MatchedErrors(tt, np.array([[2.0, 0, 0], [0, 3, 0], [0.5, 0, 0], [4, 0, 0]]), np.ones(4, bool))
    c = A.paired_comparison(a, b)
    assert c["n"] == 3 and c["a_mean_m"] == pytest.approx(1.0) and c["b_mean_m"] == pytest.approx(5.5 / 3)
    assert c["mean_diff_m"] == pytest.approx(2.5 / 3) and c["a_better_share"] == pytest.approx(2 / 3)
    late = A.paired_comparison(a, b, t_from_s=1.0)
    assert late["n"] == 2 and late["b_mean_m"] == pytest.approx(1.75)
    assert A.paired_comparison(a, b, t_from_s=10.0)["n"] == 0
    rows = A.paired_table([("a", "b", "whole drive", c)]).splitlines()
    assert rows[0].startswith("| a | b | epochs | n |")
    assert rows[2].startswith("| a | b | whole drive | 3 | 1.00 | 1.83 |")


def _prior(k, ok, reason=""):
    """What the counts read of a ``PriorMatch``."""
    return SimpleNamespace(k=k, ok=ok, reason=reason)


def test_match_counts_group_the_rejections():
    recs = [SimpleNamespace(prior=_prior(0, False, "fitness 0.30 < 0.35")),
            SimpleNamespace(prior=_prior(1, False, "fitness 0.34 < 0.35")),
            SimpleNamespace(prior=_prior(2, True)), SimpleNamespace(prior=None),
            SimpleNamespace(prior=_prior(3, False, "inlier RMSE 0.53 m > 0.65 x the 0.8 m distance"))]
    c = A.match_counts(recs)
    assert c == {"n_attempted": 4, "n_accepted": 1, "rejected": {"fitness": 2, "inlier RMSE": 1}}
    assert list(c["rejected"]) == ["fitness", "inlier RMSE"]  # most common first


# --- variants: navigator re-runs and batch re-solves ----------------------------------------


PLATFORM = Platform(SYN_FRAME, LEVER_ARM_M, ("G", "C"))


def _make(settings):
    return Navigator(settings, PLATFORM, None, None, "fgo_fixed_lag")


@pytest.fixture(scope="module")
def problem():
    """30 constructed epochs (1 m noise) with a 60 m NLOS-like delay on one satellite for 10 s,
    their events, the truth, the GNSS navigator's settings and one navigator run."""
    eps, ant = synthetic_epochs(30, 1.0, seed=4)
    for k in range(10, 20):
        eps[k].pr_m[2] += 60.0
    truth = Trajectory(np.array([e.t_s for e in eps]), ant, np.ones(30, bool))
    events = [GnssEvent(e.t_s, e) for e in eps]
    settings = NavigatorSettings.gnss(GraphSettings(), covariance=False)
    nav = _make(settings).run(events)
    return SimpleNamespace(events=events, truth=truth, settings=settings, nav=nav)


def test_lag_sweep_tends_to_the_batch(problem):
    p = problem
    ten = A.navigator_variant(_make, A.with_lag(p.settings, 10.0), p.events, "lag 10 s (done)", p.truth)
    sw = A.lag_sweep(_make, p.settings, p.events, [2, 10, 40], p.truth, done={10.0: ten})
    assert [v.label for v in sw.fixed_lag] == ["lag 2 s", "lag 10 s (done)", "lag 40 s"]
    assert sw.fixed_lag[1] is ten  # a variant already run is not run again
    assert [v.settings.graph.lag_s for v in sw.fixed_lag] == [2.0, 10.0, 40.0]
    assert p.settings.graph.lag_s == 20.0  # the variants are copies
    b = sw.batch.stats
    assert b.availability == 1.0 and b.h_mean_m < 0.5 and sw.batch.trajectory.info["looks_ahead"]
    # a window longer than the drive marginalises nothing: the smoothed output is the batch of
    # the same records
    last = sw.fixed_lag[-1]
    assert abs(last.stats.h_mean_m - b.h_mean_m) < 0.05
    assert A.max_difference_m(last.trajectory, sw.batch.trajectory) < 0.2
    assert A.max_difference_m(sw.fixed_lag[0].trajectory, sw.batch.trajectory) > \
        A.max_difference_m(last.trajectory, sw.batch.trajectory)
    for v in sw.fixed_lag:
        assert v.filter_stats is not None and v.filter_stats.h_mean_m >= v.stats.h_mean_m - 0.05
        assert v.latency["n"] == 30 and math.isfinite(v.latency["p95_ms"])
        assert v.filter_trajectory.source == "fgo_fixed_lag_filter" and v.trajectory.source == "fgo_fixed_lag"
    lines = sw.table().splitlines()
    assert lines[0].startswith("| lag (s) | H mean (m) | H p95 (m) |") and len(lines) == 2 + 4
    assert lines[2].startswith("| 2 |") and lines[-1].startswith("| batch (∞) |")
    with pytest.raises(ValueError, match="truth"):
        A.lag_sweep(_make, p.settings, p.events, [5], None)


def test_kernel_ablation_in_the_batch_and_online(problem):
    p = problem
    kernels = [("none", 1.0), ("huber", 1.345), ("cauchy", 2.0)]
    ab = A.kernel_ablation(p.nav, kernels, truth=p.truth)
    assert [v.label for v in ab] == ["none", "huber k=1.345", "cauchy k=2"]
    assert [v.settings.graph.pseudorange_robust.kernel.value for v in ab] == ["none", "huber", "cauchy"]
    none, huber, cauchy = (v.stats.h_mean_m for v in ab)
    assert none > 3.0 > huber > cauchy  # the delayed satellite pulls the unprotected solution away
    # the configured kernel is Cauchy k = 2: the same solve as the navigator's own batch
    ref = pg.solve_batch(p.nav)
    np.testing.assert_allclose(ab[2].trajectory.pos_ecef_m, ref.pos_ecef_m, atol=1e-9)
    again = A.batch_variant(p.nav, "again")
    assert again.trajectory.source == "again"
    assert A.max_difference_m(again.trajectory, ref) == pytest.approx(0.0, abs=1e-9)
    assert p.nav.s is p.settings  # the variants solved on a copy: the navigator keeps its settings
    # without a LiDAR pg.solve_batch solves the records as they are: passes=0 explicitly is the same
    held = A.kernel_ablation(p.nav, kernels[:1], passes=0, truth=p.truth)[0]
    assert A.max_difference_m(held.trajectory, ab[0].trajectory) == pytest.approx(0.0, abs=1e-9)
    on = A.online_kernel_ablation(_make, p.settings, p.events, kernels[:2], truth=p.truth)
    assert [v.label for v in on] == ["none", "huber k=1.345"] and all(v.navigator is not None for v in on)
    assert on[0].filter_stats.h_mean_m > 3.0 > on[1].filter_stats.h_mean_m
    t = A.variants_table(ab + on).splitlines()
    assert t[0].startswith("| variant | H mean (m) |") and t[2].startswith("| none |") and len(t) == 7
    assert t[2].split(" | ")[7] == "–" and t[5].split(" | ")[7] != "–"  # zero-delay errors of the online runs only
    assert A.kernel_label("none", 3.0) == "none" and A.kernel_label("dcs", 1.0) == "dcs k=1"
    with pytest.raises(ValueError, match="factor"):
        A.kernel_ablation(p.nav, [("huber", 1.0)], factor="lidar_robust")
    with pytest.raises(ValueError, match="factor"):
        A.online_kernel_ablation(_make, p.settings, p.events, [("huber", 1.0)], factor="lidar_robust")


def test_settings_variants_are_copies():
    s = NavigatorSettings.gnss(GraphSettings())
    a = A.with_kernel(s, "prior_robust", "cauchy", 2.0)
    assert a.fusion.prior_robust.kernel.value == "cauchy" and a.fusion.prior_robust.k == 2.0
    assert s.fusion.prior_robust.kernel.value == "huber" and a.graph == s.graph
    d = A.with_kernel(s, "doppler_robust", "dcs", 4.0)
    assert d.graph.doppler_robust.kernel.value == "dcs" and d.graph.pseudorange_robust == s.graph.pseudorange_robust
    assert A.with_lag(s, 5).graph.lag_s == 5.0 and s.graph.lag_s == 20.0
    with pytest.raises(ValueError, match="factor"):
        A.with_kernel(s, "odometry_robust", "huber", 1.0)


def test_comparison_figures(problem):
    p = problem
    sw = A.lag_sweep(_make, p.settings, p.events, [2, 40], p.truth)
    fig = A.plot_lag_sweep(sw)
    assert len(fig.axes) == 2 and fig.axes[0].get_xlabel() == "lag (s)"
    ab = A.kernel_ablation(p.nav, [("none", 1.0), ("cauchy", 2.0)], truth=p.truth)
    on = A.online_kernel_ablation(_make, p.settings, p.events, [("none", 1.0), ("cauchy", 2.0)], truth=p.truth)
    fig = A.plot_kernel_ablation({"batch": ab, "online": on}, zero_delay=["online"])
    assert len(fig.axes) == 2 and [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["none", "cauchy k=2"]
    bars = [r.get_height() for r in fig.axes[1].patches]
    assert bars == pytest.approx([v.filter_stats.h_mean_m for v in on])  # the online panel: zero-delay errors
    trajs = {"fgo_fixed_lag": sw.fixed_lag[0].filter_trajectory, "fgo_batch": sw.batch.trajectory}
    fig = A.plot_latency(trajs, ["fgo_fixed_lag", "fgo_batch"])
    assert len(fig.axes[0].get_lines()) == 1  # the batch has no per-epoch latency
    errs = {n: A.method_errors(tr, p.truth) for n, tr in trajs.items()}
    fig = A.plot_error_over_time(errs)
    assert len(fig.axes[0].get_lines()) == 2 and fig.axes[0].get_yscale() == "symlog"
    fig = A.plot_error_cdf(errs)
    assert len(fig.axes[0].get_lines()) == 2 and fig.axes[0].get_xscale() == "log"


@pytest.mark.parametrize("reason, key", [
    ("fitness 0.21 < 0.35", "fitness"),
    ("structure share 0.12 < 0.3 (points above the ground on modelled walls)", "structure share"),
    ("inlier RMSE 0.81 m > 0.6 x the 1.0 m correspondence distance", "inlier RMSE"),
    ("jump 3.2 m from the guess > 2.0 m", "jump"),
    ("26 features match the model (< 30)", "features match the model"),  # was '26'
    ("features leave a direction unconstrained (sigma 4.1 m > 3 m)", "features leave a direction unconstrained"),
    ("ICP returned a non-finite pose", "ICP returned a non-finite pose"),
    ("", "rejected"),
])
def test_rejection_reasons_are_counted_by_their_words_not_their_numbers(reason, key):
    from pgnss_graph.analysis.comparison import reason_key

    assert reason_key(reason) == key


def test_rejection_reasons_merge_the_same_rule_at_different_numbers():
    from types import SimpleNamespace

    pri = [SimpleNamespace(ok=False, reason=r) for r in ("26 features match the model (< 30)",
                                                          "12 features match the model (< 30)", "fitness 0.2 < 0.35")]
    assert A.rejection_reasons(pri + [SimpleNamespace(ok=True, reason="")]) == {
        "features match the model": 2, "fitness": 1}
