"""Error statistics on constructed trajectories with known errors."""

import numpy as np
import pytest

from pgnss_graph.evaluation.metrics import evaluate, fixes_of, match
from pgnss_graph.evaluation.trajectory_io import Trajectory, read_trajectory, static_point
from pgnss_graph.errors import InputFileError
from pgnss_graph.frames import EnuFrame, geodetic_to_ecef

ORIGIN = geodetic_to_ecef(np.deg2rad(22.3), np.deg2rad(114.2), 5.0)
FRAME = EnuFrame.at(ORIGIN)


def _truth(n=100):
    t = 1.2e9 + np.arange(n, dtype=float)
    enu = np.stack([10.0 * np.arange(n), np.zeros(n), np.zeros(n)], axis=1)  # 10 m/s east
    return Trajectory(t, FRAME.to_ecef(enu), np.ones(n, bool))


def test_known_offsets_give_known_statistics():
    tr = _truth()
    enu_err = np.zeros((100, 3))
    enu_err[:, 0] = 3.0
    enu_err[:, 1] = 4.0  # horizontal 5 m
    enu_err[:, 2] = np.where(np.arange(100) % 2 == 0, 2.0, -2.0)
    enu = FRAME.to_enu(tr.pos_ecef_m) + enu_err
    est = Trajectory(tr.t_gps_s.copy(), FRAME.to_ecef(enu), np.ones(100, bool))
    s = evaluate(est, tr)
    assert s.h_mean_m == pytest.approx(5.0, abs=1e-3) and s.h_std_m == pytest.approx(0.0, abs=1e-3)
    assert s.v_rms_m == pytest.approx(2.0, abs=1e-3) and s.availability == 1.0 and s.n_epochs == 100


def test_missing_and_unavailable_epochs_count_against_availability():
    tr = _truth()
    keep = np.arange(100) % 4 != 1  # drop a quarter of the rows (as .pos files do)
    avail = np.ones(keep.sum(), bool)
    avail[:5] = False  # and 5 present but unavailable
    est = Trajectory(tr.t_gps_s[keep], tr.pos_ecef_m[keep], avail)
    s = evaluate(est, tr)
    assert s.n_epochs == 100 and s.n_available == 75 - 5
    assert s.availability == pytest.approx(0.70)


def test_fixes_only_counts_predicted_states_as_no_solution():
    """A run's figure (metrics.json) leaves out the states predicted through an outage; the
    public evaluate gives it with fixes_only=True (pg.ukf's 4.62 m against the run's 4.87 m on
    family_supertall was this difference)."""
    tr = _truth()
    err = np.where(np.arange(100) < 90, 1.0, 11.0)  # the last ten: predicted, 11 m off
    enu = FRAME.to_enu(tr.pos_ecef_m) + np.stack([err, np.zeros(100), np.zeros(100)], axis=1)
    status = np.where(np.arange(100) < 90, "fix", "predicted").astype(object)
    est = Trajectory(tr.t_gps_s.copy(), FRAME.to_ecef(enu), np.ones(100, bool), status=status)
    every, fixes = evaluate(est, tr), evaluate(est, tr, fixes_only=True)
    assert every.h_mean_m == pytest.approx(2.0, abs=1e-6) and every.availability == 1.0
    assert fixes.h_mean_m == pytest.approx(1.0, abs=1e-6) and fixes.n_available == 90
    assert fixes.availability == pytest.approx(0.9)
    pred = evaluate(fixes_of(est, predicted=True), tr)
    assert pred.n_available == 10 and pred.h_mean_m == pytest.approx(11.0, abs=1e-6)
    assert np.asarray(est.available).all()  # a copy: the input keeps its states


def test_truth_is_interpolated_to_the_estimate_time():
    tr = _truth()
    # Estimate tagged 3 ms early (receiver clock offset tags), positioned where the truth
    # trajectory is at that instant: the error must be ~0, not 3 cm.
    t = tr.t_gps_s - 0.003
    enu = FRAME.to_enu(tr.pos_ecef_m) - np.array([0.03, 0.0, 0.0])
    s = evaluate(Trajectory(t, FRAME.to_ecef(enu), np.ones(100, bool)), tr)
    assert s.h_max_m < 1e-4


def test_static_point_forms():
    a = static_point("35.134707705,136.977577939,104.853")
    b = static_point(",".join(str(v) for v in a.pos_ecef_m[0]))
    assert np.allclose(a.pos_ecef_m, b.pos_ecef_m)
    est = Trajectory(np.arange(3.0), np.repeat(a.pos_ecef_m, 3, axis=0), np.array([1, 1, 0], bool))
    m = match(est, a)
    assert m.available.tolist() == [True, True, False] and np.nanmax(m.horizontal_m) < 1e-6
    with pytest.raises(InputFileError):
        static_point("1,2")


def test_readers_detect_formats(tmp_path):
    csv = tmp_path / "gt.csv"
    csv.write_text("2051,46701,22.30115538,114.17900033,6.59589290\n2051,46702,22.30115530,114.17900034,6.585\n")
    tr = read_trajectory(csv)
    assert len(tr) == 2 and tr.t_gps_s[0] == 2051 * 604800 + 46701
    sol = tmp_path / "sol.csv"
    sol.write_text("gps_week,tow_s,status,x_m,y_m,z_m,lat_deg,lon_deg,height_m,n_sat,hdop\n"
                   "2051,1.0,fix,-2419215.0,5385498.0,2405403.0,,,,8,1.0\n"
                   "2051,2.0,unavailable,,,,,,,0,\n")
    tr = read_trajectory(sol)
    assert tr.available.tolist() == [True, False]
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(InputFileError, match="no GPS week"):
        read_trajectory(bad)
    tum = tmp_path / "t.tum"
    tum.write_text("1.0 1 2 3 0 0 0 1\n")
    with pytest.raises(InputFileError, match="ENU origin"):
        read_trajectory(tum)
    tr = read_trajectory(tum, enu_origin_ecef_m=ORIGIN)
    assert np.allclose(FRAME.to_enu(tr.pos_ecef_m), [[1, 2, 3]])


SOL_HEADER = "gps_week,tow_s,status,x_m,y_m,z_m,lat_deg,lon_deg,height_m,n_sat,hdop\n"
SOL_ROW = "2051,{t},fix,-2419215.0,5385498.0,2405403.0,22.3,114.2,5.0,8,1.0\n"


@pytest.mark.parametrize("text, message", [
    # a last row cut mid-number: before issue 12 read as a fix 2,000 km off
    (SOL_HEADER + SOL_ROW.format(t=1.0) + "2051,2.0,fix,-2419215.0,5385498.0,24", r"gt\.csv:3: row has 6 fields"),
    ("2051,1,22.3,114.2,5.0\n2051,2,95.0,114.2,5.0\n", r"gt\.csv:2: latitude 95 deg"),
    ("2051,1,22.3,114.2,5.0\n2051,2,22.3,214.2,5.0\n", r"gt\.csv:2: longitude 214.2 deg"),
    ("2051,1,22.3,114.2,5.0\n2051,2,nan,114.2,5.0\n", r"gt\.csv:2: latitude nan"),
    (SOL_HEADER + "2051,1.0,fix,nan,5385498.0,2405403.0,,,,8,1.0\n", r"gt\.csv:2: position .* not finite"),
    ("2051,1,22.3,114.2,5.0\n2051,nan,22.3,114.2,5.0\n", r"gt\.csv:2: time is not finite"),
    ("2051,1,22.3,114.2,5.0\n2051,1,22.4,114.2,5.0\n", r"gt\.csv:2: epoch .* repeats line 1 .* m apart"),
    ("2051,1,22.3,114.2,5.0\n2051,2,22.3,114.2,50000\n", r"gt\.csv:2: ground-truth position is 50000 m"),
])
def test_readers_reject_impossible_rows_naming_the_line(tmp_path, text, message):
    p = tmp_path / "gt.csv"
    p.write_text(text)
    with pytest.raises(InputFileError, match=message):
        read_trajectory(p, truth=True)


def test_repeated_truth_epochs_are_dropped_once_with_a_warning(tmp_path, caplog):
    p = tmp_path / "gt.csv"
    p.write_text("2051,1,22.3,114.2,5.0\n2051,2,22.3,114.2,5.0\n2051,2,22.3,114.2,5.0\n"
                 "2051,2,22.3,114.2,5.2\n2051,3,22.3,114.2,5.0\n")
    tr = read_trajectory(p, truth=True)
    assert tr.t_gps_s.tolist() == [2051 * 604800 + s for s in (1.0, 2.0, 3.0)]
    assert "2 repeated epoch(s) dropped" in caplog.text and "line 3" in caplog.text
    est = Trajectory(tr.t_gps_s.copy(), tr.pos_ecef_m.copy(), np.ones(3, bool))
    assert evaluate(est, tr).n_epochs == 3  # counted once each


def test_estimates_may_be_far_off_but_truth_and_points_may_not(tmp_path):
    p = tmp_path / "est.csv"
    p.write_text(SOL_HEADER + "2051,1.0,fix,-2419215.0,5385498.0,2455403.0,,,,8,1.0\n")  # 50 km off
    assert read_trajectory(p).available.all()
    with pytest.raises(InputFileError, match="from the ellipsoid"):
        read_trajectory(p, truth=True)
    for text, message in (("95,114,0", "latitude 95"), ("22,114,20000", "height 20000"),
                          ("1e7,0,0", "from the ellipsoid"), ("22,nan,0", "not finite")):
        with pytest.raises(InputFileError, match=message):
            static_point(text)


def test_epoch_error_table_round_trips_through_errors_csv(tmp_path):
    """Two trajectories over different spans on one time base: each one's horizontal errors at
    its epochs, empty where it has none; the file reads back to the same arrays."""
    from pgnss_graph.evaluation.metrics import common_epoch_means, epoch_error_table
    from pgnss_graph.io.solution_files import read_epoch_errors, write_epoch_errors

    tr = _truth(20)
    enu = FRAME.to_enu(tr.pos_ecef_m)
    a = Trajectory(tr.t_gps_s.copy(), FRAME.to_ecef(enu + [3.0, 4.0, 0.0]), np.arange(20) >= 5)  # a late start
    b = Trajectory(tr.t_gps_s[:12].copy(), FRAME.to_ecef(enu[:12] + [0.0, 1.0, 0.0]), np.ones(12, bool))
    t, names, H = epoch_error_table({"a": match(a, tr), "b": match(b, tr)})
    assert names == ["a", "b"] and t.size == 20
    np.testing.assert_allclose(H[5:, 0], 5.0, atol=1e-6)
    assert np.isnan(H[:5, 0]).all() and np.isnan(H[12:, 1]).all()
    np.testing.assert_allclose(H[:12, 1], 1.0, atol=1e-6)
    back = read_epoch_errors(write_epoch_errors(tmp_path / "errors.csv", t, names, H))
    for j, n in enumerate(names):
        np.testing.assert_allclose(back[n][0], t, atol=1e-4)
        np.testing.assert_allclose(back[n][1], H[:, j], atol=1e-4)  # NaN where NaN
    ma, mb, n = common_epoch_means(back["a"], back["b"])
    assert n == 7 and ma == pytest.approx(5.0, abs=1e-3) and mb == pytest.approx(1.0, abs=1e-3)
    (tmp_path / "bad.csv").write_text("time,a\n1,2\n")
    with pytest.raises(InputFileError, match="bad.csv.*not a per-epoch error table"):
        read_epoch_errors(tmp_path / "bad.csv")
