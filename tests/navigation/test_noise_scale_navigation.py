"""The navigators weigh the GNSS with the scale its recent residuals give (``gnss.noise_scale``).

On the short test drive: the scale stays 1 until enough residuals were seen and then falls
below 1 (the simulator's code noise is smaller than sigma0 = 3 m states); the signals the graph
uses carry the receiver's sigmas times that scale, with the decisions' correction variances
added after it; the offline batch re-decides from the same scale; and an epoch's scale does not
change when the drive is cut after it (causal).
"""

from __future__ import annotations

import numpy as np
import pytest

import pgnss_graph as pg
from pgnss_graph.gnss.noise_scale import scaled_epoch
from pgnss_graph.navigation.batch import OfflineBatch


def _settings(ds, kind: str, **scale):
    s = pg.navigator_settings(ds, kind)
    ns = s.graph.noise_scale.model_copy(update={"enabled": True, **scale})
    return s.model_copy(update={"graph": s.graph.model_copy(update={"noise_scale": ns})})


@pytest.fixture(scope="module")
def ds():
    return pg.load_dataset(pg.config_path("run_short_test.yaml"))


@pytest.fixture(scope="module")
def fusion(ds):
    lid = ds.recorded_lidar()
    nav = pg.navigator(ds, "fusion", settings=_settings(ds, "fusion"), lidar=lid)
    return nav.run(ds.recorded_events(lid))


def test_the_scale_leaves_one_and_reaches_the_graph(fusion):
    recs = [r for r in fusion.records if r.used is not None]
    scales = np.array([r.noise_scale for r in recs])
    assert scales[0] == 1.0 and scales[-1] < 0.6
    lo = fusion.s.graph.noise_scale.min_scale
    assert (scales >= lo - 1e-12).all() and (scales <= 1.0).all()
    for r in recs:
        expect = r.decisions.apply(scaled_epoch(r.epoch, r.noise_scale))
        np.testing.assert_allclose(r.used.pr_sigma_m, expect.pr_sigma_m)
        if r.used.sd_sigma_m is not None:
            np.testing.assert_allclose(r.used.sd_sigma_m, expect.sd_sigma_m)
    # a signal without a correction variance is the receiver's sigma times the scale
    r = recs[-1]
    kept = np.isfinite(r.decisions.extra_var_m2)
    plain = (r.decisions.extra_var_m2[kept] == 0)
    np.testing.assert_allclose(r.used.pr_sigma_m[plain], r.epoch.pr_sigma_m[kept][plain] * r.noise_scale)


def test_the_batch_redecides_with_the_recorded_scale(fusion):
    b = OfflineBatch(fusion, "fusion_batch")
    epochs = b.redecide(fusion.trajectory(smoothed=True), fusion.footprints)
    for r, ep, d in zip(fusion.records, epochs, b.decisions):
        if d is None or r.used is None:
            continue
        kept = np.isfinite(d.extra_var_m2)
        expect = np.sqrt((r.epoch.pr_sigma_m[kept] * r.noise_scale) ** 2 + d.extra_var_m2[kept])
        np.testing.assert_allclose(ep.pr_sigma_m, expect)


def test_an_epochs_scale_ignores_later_data(ds):
    s = _settings(ds, "gnss")
    whole = pg.navigator(ds, "gnss", settings=s, lidar=False).run(ds.events(lidar=False))
    t_cut = whole.records[len(whole.records) // 2].epoch.t_s
    cut = pg.navigator(ds, "gnss", settings=s, lidar=False).run(ds.events(lidar=False, t_end_s=t_cut))
    n = len(cut.records)
    assert 0 < n < len(whole.records)
    assert [r.noise_scale for r in cut.records] == [r.noise_scale for r in whole.records[:n]]
    assert min(r.noise_scale for r in cut.records) < 1.0
