import numpy as np
import pytest

from pgnss_graph.gnss.time import civil_to_gps, gps_seconds, gps_to_civil, normalise, time_diff_s


def test_gps_epoch_and_known_dates():
    assert civil_to_gps(1980, 1, 6, 0, 0, 0.0) == (0, 0.0)
    # 2019-04-28 is a Sunday, start of GPS week 2051 (the TST ground truth uses week 2051).
    assert civil_to_gps(2019, 4, 28, 12, 58, 21.0) == (2051, 46701.0)
    # Week rollover 2 (2019-04-07 00:00 is week 2048).
    assert civil_to_gps(2019, 4, 7, 0, 0, 0.0) == (2048, 0.0)
    # Leap-day handling.
    assert civil_to_gps(2024, 2, 29, 0, 0, 0.0)[1] == 4 * 86400.0


@pytest.mark.parametrize("date", [(2005, 4, 2, 0, 0, 30.0), (2021, 6, 10, 3, 35, 54.005),
                                  (2000, 2, 29, 23, 59, 59.5), (2100, 3, 1, 0, 0, 0.0)])
def test_civil_round_trip(date):
    week, tow = civil_to_gps(*date)
    back = gps_to_civil(week, tow)
    assert back[:5] == date[:5]
    assert back[5] == pytest.approx(date[5], abs=1e-9)


def test_time_diff_keeps_precision_across_weeks():
    d = time_diff_s(2051, 0.25, 2050, 604799.75)
    assert d == pytest.approx(0.5, abs=1e-12)
    w, t = normalise(np.array([2050, 2050]), np.array([-1.0, 604801.0]))
    assert w.tolist() == [2049, 2051] and t.tolist() == [604799.0, 1.0]
    assert gps_seconds(1, 2.0) == 604802.0
