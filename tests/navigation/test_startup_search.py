"""The city-model search waits until it can reach where the receiver may be (issue 17).

A lost navigator (start-up, or no accepted match for a while) searches the city model within
``max_search_m`` of its prediction. When 2.5 sigma of its own prediction is wider than that, a
match found inside the radius is as likely the next block's canyon as the right one
(``family_supertall``: the first search started from a shadow fix 76 m off that stated 6 m and
locked one block over; every later match followed it, 78 m off for the whole drive). So no match
is tried while lost and 2.5 sigma > ``max_search_m``; the shadow fix's spread does not count,
being the spread within its own candidates' disk.
"""

from __future__ import annotations

import pytest

import pgnss_graph as pg


def _run(init_sigma_h_m: float):
    ds = pg.load_dataset(pg.config_path("run_short_test.yaml"))
    s = pg.navigator_settings(ds, "fusion")
    s = s.model_copy(update={"init_sigma_h_m": init_sigma_h_m})
    lid = ds.recorded_lidar()
    nav = pg.navigator(ds, "fusion", settings=s, lidar=lid)
    nav.run(ds.recorded_events(lid))
    return nav


@pytest.fixture(scope="module")
def wide():
    return _run(20.0)


def test_no_match_while_the_search_cannot_reach(wide):
    reach = wide.s.max_search_m / 2.5
    attempted = [r for r in wide.records if r.prior is not None]
    assert attempted, "the drive has matches"
    first = attempted[0].k
    pred = {e.k: e.sigma_h_pred_m for e in wide.history if not e.smoothed}
    # before the first match the prediction was too wide to search, though a scan was there
    waited = [r for r in wide.records if r.k < first and r.lidar is not None]
    assert waited and all(pred[r.k] > reach for r in waited)
    assert pred[first] <= reach + 1e-9


def test_a_narrow_start_searches_at_once(wide):
    narrow = _run(5.0)
    first_narrow = next(r.k for r in narrow.records if r.prior is not None)
    first_wide = next(r.k for r in wide.records if r.prior is not None)
    assert first_narrow < first_wide


def test_search_radius_rule():
    from pgnss_graph.navigation.matching import search_radius_m

    assert search_radius_m(False, 50.0, 50.0, 12.0, 24.0) == 0.0  # not lost: a plain match
    assert search_radius_m(True, 9.6, 2.0, 12.0, 24.0) == 12.0   # reaches: clipped up
    assert search_radius_m(True, 9.0, 9.0, 12.0, 24.0) == pytest.approx(22.5)
    assert search_radius_m(True, 9.7, 2.0, 12.0, 24.0) is None   # 24.25 m > 24 m: waits
    # a confident shadow fix does not stand in for a wide prediction
    assert search_radius_m(True, 20.0, 1.0, 12.0, 24.0) is None
