"""Event sources: a live receiver's epochs, built one at a time, are the events a whole file gives;
replays are in time order with IMU samples before the events stamped at their end."""

from __future__ import annotations

import numpy as np
import pytest

import pgnss_graph as pg
from pgnss_graph.errors import PgnssError
from pgnss_graph.navigation.events import GnssEvent, ImuEvent, LidarEvent, OrderChecker, sort_key
from pgnss_graph.navigation.sources import GnssEventBuilder, gnss_inputs, replay


@pytest.fixture(scope="module")
def short():
    return pg.load_dataset(pg.config_path("run_short_test.yaml"))


def test_epoch_by_epoch_events_equal_the_file_events(short):
    d = short.data
    whole = gnss_inputs(d.rover, d.nav, d.systems, short.config.graph, base=d.base, base_pos_ecef_m=d.base_pos_ecef_m)
    b = GnssEventBuilder(d.nav, d.systems, short.config.graph, base_pos_ecef_m=d.base_pos_ecef_m,
                         x0_ecef_m=d.rover.header.approx_pos_ecef_m, interval_s=d.rover.header.interval_s)
    t_base = d.base.epoch_tow_s
    live = []
    j = 0
    for i in range(d.rover.n_epochs):
        ep = d.rover.epochs(i, i + 1)
        while j < t_base.size and t_base[j] <= ep.epoch_tow_s[0] + 0.05:  # base epochs received so far
            b.push_base(d.base.epochs(j, j + 1))
            j += 1
        live.append(b.event(ep))
    assert len(live) == len(whole.events)
    for a, e in zip(whole.events, live):
        x, y = a.epoch, e.epoch
        assert x.index == y.index and x.t_s == y.t_s and np.array_equal(x.sat, y.sat)
        assert np.array_equal(x.rec_index, y.rec_index)
        np.testing.assert_allclose(y.pr_m, x.pr_m, atol=1e-6)
        np.testing.assert_allclose(y.sd_m, x.sd_m, atol=1e-6)
        np.testing.assert_allclose(y.sat_pos_ecef_m, x.sat_pos_ecef_m, atol=1e-6)
        np.testing.assert_allclose(y.spp_ecef_m, x.spp_ecef_m, atol=1e-3)


def test_replay_is_time_ordered_with_imu_first(short):
    ev = list(short.events(lidar=True, t_end_s=short.gnss().events[0].t_s + 3.0))
    keys = [sort_key(e) for e in ev]
    assert keys == sorted(keys)
    kinds = {type(e) for e in ev}
    assert kinds == {GnssEvent, LidarEvent, ImuEvent}
    # the IMU samples an event needs arrive before it: every GNSS epoch is preceded by a chunk
    # whose last sample is at or before it, and no later sample has arrived yet
    seen = -np.inf
    for e in ev:
        if isinstance(e, ImuEvent):
            assert e.samples.t_s[0] > seen and e.samples.t_s[-1] == e.t_s
            seen = e.t_s
        elif isinstance(e, GnssEvent):
            assert seen <= e.t_s + 1e-6


def test_out_of_order_events_are_refused():
    chk = OrderChecker()
    first = GnssEvent(10.0, None)  # the checker reads only the stamps
    chk(first)
    with pytest.raises(PgnssError, match="out of time order"):
        chk(GnssEvent(9.0, None))


def test_replay_stops_at_the_end_time(short):
    g = short.gnss().events
    t_end = g[0].t_s + 5.0
    assert max(e.t_s for e in replay(g, None, None, t_end)) <= t_end
