"""The city-model search waits until it can reach where the receiver may be (issue 17).

A lost navigator (start-up, or no accepted match for a while) searches the city model within
``max_search_m`` of its prediction. When 2.5 sigma of its own prediction is wider than that, a
match found inside the radius is as likely the next block's canyon as the right one
(``family_supertall``: the first search started from a shadow fix 76 m off that stated 6 m and
locked one block over; every later match followed it, 78 m off for the whole drive). So no match
is tried while lost and 2.5 sigma > ``max_search_m``; the shadow fix's spread does not count,
being the spread within its own candidates' disk. Nor is one tried at an epoch whose signals,
after the NLOS decisions, have no measurement beyond the unknowns: there no residual checks the
prediction's sigma (seed 25 of the seed sweep searched 23 m off stating 8.8 m from four
satellites and locked 17 m off for the whole drive).
"""

from __future__ import annotations

import pytest

import pgnss_graph as pg


def _run(init_sigma_h_m: float, **options):
    ds = pg.load_dataset(pg.config_path("run_short_test.yaml"))
    s = pg.navigator_settings(ds, "fusion")
    s = s.model_copy(update={"init_sigma_h_m": init_sigma_h_m, **options})
    lid = ds.recorded_lidar()
    nav = pg.navigator(ds, "fusion", settings=s, lidar=lid)
    nav.run(ds.recorded_events(lid))
    return nav


@pytest.fixture(scope="module")
def wide():
    return _run(20.0)


def _consistent(nav, r) -> bool:
    """The epoch's signals have the redundancy a search needs (navigator.search_min_redundancy)."""
    from pgnss_graph.gnss.consistency import snapshot_consistency

    return snapshot_consistency(r.used, 0.5, 1)[2] >= nav.s.search_min_redundancy


def test_no_match_while_the_search_cannot_reach(wide):
    reach = wide.s.max_search_m / 2.5
    attempted = [r for r in wide.records if r.prior is not None]
    assert attempted, "the drive has matches"
    first = attempted[0]
    pred = {e.k: e.sigma_h_pred_m for e in wide.history if not e.smoothed}
    # before the first match the prediction was too wide to search, or the epoch's signals could
    # not vouch for it, though a scan was there
    waited = [r for r in wide.records if r.k < first.k and r.lidar is not None]
    assert waited and all(pred[r.k] > reach or not _consistent(wide, r) for r in waited)
    assert any(pred[r.k] > reach for r in waited)
    assert pred[first.k] <= reach + 1e-9 and _consistent(wide, first)


def test_search_needs_a_redundant_signal():
    """search_vouched on constructed epochs: nine satellites of two constellations (four
    redundant), then cut to five (G 3, C 2: none redundant) and six (one)."""
    import dataclasses

    import numpy as np

    from pgnss_graph.navigation.matching import search_vouched
    from tests.estimators.test_ukf import _epoch

    ep = _epoch(np.array([3.0, 4.0, 1.0]), 0, np.random.default_rng(11))
    assert search_vouched(ep) and search_vouched(ep, 4) and not search_vouched(ep, 5)
    keep = np.zeros(ep.n, bool)
    keep[[0, 1, 2, 5, 6]] = True
    five = dataclasses.replace(ep, pr_m=np.where(keep, ep.pr_m, np.nan))
    assert sorted(set(ep.system[keep])) == ["C", "G"]
    assert not search_vouched(five) and search_vouched(five, 0)
    keep[3] = True
    assert search_vouched(dataclasses.replace(ep, pr_m=np.where(keep, ep.pr_m, np.nan)))
    # with the chi-square test, one reflected signal among the nine refuses the search
    bad = dataclasses.replace(ep, pr_m=ep.pr_m.copy())
    bad.pr_m[4] += 60.0
    assert search_vouched(bad) and not search_vouched(bad, 1, 0.99)


def test_a_narrow_start_searches_at_once():
    # the reach rule alone (search_min_redundancy 0: every epoch may vouch)
    narrow, wide = _run(5.0, search_min_redundancy=0), _run(20.0, search_min_redundancy=0)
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


@pytest.mark.slow
def test_seed_25_locks_on_the_right_street(tmp_path):
    """Seed 25 of the seed sweep's short drive: a search at an epoch of four satellites, 23 m off
    and stating 8.8 m, locked 17 m off for the whole drive (fusion_batch 16.2 m). Waiting for an
    epoch with a redundant signal, the first match lands within 2 m and the navigator stays
    there."""
    import numpy as np

    from pgnss_graph.sweep.spec import SweepSpec, expand_cells

    spec = SweepSpec.model_validate({"name": "seed25", "scenarios": [str(pg.config_path("run_short_test.yaml"))],
                                     "seeds": [25], "methods": ["fusion_batch"]})
    cell = expand_cells(spec, tmp_path)[0]
    cell.scenario_file.parent.mkdir(parents=True, exist_ok=True)
    cell.scenario_file.write_text(cell.scenario_yaml)
    ds = pg.load_dataset(cell.config)
    lid = ds.recorded_lidar()
    nav = pg.navigator(ds, "fusion", lidar=lid)
    nav.run(ds.recorded_events(lid))
    first = next(r.k for r in nav.records if r.prior is not None and r.prior.ok)
    T, fr = ds.truth, ds.frame
    err = []
    for e in nav.history:
        i = int(np.argmin(np.abs(T.t_gps_s - e.t_s)))
        d = fr.R_enu_ecef @ (e.antenna_ecef_m - T.pos_ecef_m[i])
        err.append(float(np.hypot(d[0], d[1])))
    err = np.array(err)
    assert err[first] < 2.0
    assert np.median(err[first:]) < 1.5 and np.percentile(err[first:], 95) < 3.0



def _run_lag(hold_s: float, lag_s: float = 5.0):
    """The fusion navigator on the short drive, streamed: (navigator, every estimate in the order
    put out)."""
    ds = pg.load_dataset(pg.config_path("run_short_test.yaml"))
    s = pg.navigator_settings(ds, "fusion")
    s = s.model_copy(update={"init_sigma_h_m": 20.0, "hold_until_match_s": hold_s,
                             "graph": s.graph.model_copy(update={"lag_s": lag_s})})
    lid = ds.recorded_lidar()
    nav = pg.navigator(ds, "fusion", settings=s, lidar=lid)
    out = [e for ev in ds.recorded_events(lid) for e in nav.push(ev)] + nav.finish()
    return nav, out


def _smoothed_out_before_the_first_match(nav, out) -> tuple[int, int]:
    """(first accepted match's epoch, smoothed estimates put out up to and including its epoch)."""
    first = next(r.k for r in nav.records if r.prior is not None and r.prior.ok)
    i = next(n for n, e in enumerate(out) if e.k == first and not e.smoothed)
    return first, sum(e.smoothed for e in out[:i + 1])


def test_the_window_holds_until_the_first_match():
    """navigator.hold_until_match_s: before its first accepted match a fusion navigator lets no
    state leave its window (so the match reaches them); with 0, states leave lag_s after
    their epoch as always. The first match itself comes at the same epoch."""
    (held, out_h), (plain, out_p) = _run_lag(60.0), _run_lag(0.0)
    (k_h, n_h), (k_p, n_p) = _smoothed_out_before_the_first_match(held, out_h), \
        _smoothed_out_before_the_first_match(plain, out_p)
    assert k_h == k_p and k_h > 6, "the short drive's first match comes after the 5 s window"
    assert n_h == 0 and n_p > 0
    # afterwards the held states leave, every one once
    ks = [e.k for e in out_h if e.smoothed]
    assert len(ks) == len(set(ks)) and set(ks) == {e.k for e in out_h if not e.smoothed}
