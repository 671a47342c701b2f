"""The run report on blocks the writer must survive: a drive with no NLOS at all (recall
undefined) and the odometry gate's section."""

from pgnss_graph.evaluation.report import write_report


def test_open_sky_report_with_undefined_recall_and_gate_section(tmp_path):
    metrics = {"complete": True, "methods": {},
               "nlos": {"precision": 0.0, "recall": None, "n_flagged": 2, "n_true": 0, "n_evaluated": 900,
                        "n_corrected": 0, "n_excluded": 2, "frames_used": 80, "seconds_per_frame": 0.05},
               "fusion": {"odometry": {"frames_registered": 800, "frames_skipped": 0, "seconds_per_frame": 0.02,
                                       "relative_poses": 70, "epochs": 80,
                                       "gate": {"fusion_fixed_lag": {
                                           "intervals": 79, "used": 70, "rejected": 1, "untested": 8,
                                           "degenerate": 60, "threshold_nis": 13.8,
                                           "rejections": [{"k": 12, "nis": 40.0, "reason": "inconsistent"}]}},
                                       "degeneracy": {"median": 0.001, "min": 0.0001, "degenerate_intervals": 60}},
                          "matching": {}}}
    p = write_report(tmp_path / "report.md", "open", metrics, {}, [], "truth")
    text = p.read_text()
    assert "precision 0.000, recall -" in text
    assert "| fusion_fixed_lag | 79 | 70 | 1 | 8 | 60 |" in text and "epoch 12: inconsistent" in text
