"""A LiDAR folder must line up with the GNSS: an absolute start or stamps, and overlapping times.

Before, KITTI and PCD frames were stamped from Unix time 0 + i / rate: with a ``rinex`` data set
perception found no frame silently and the fusion died in a GTSAM dump.
"""

from __future__ import annotations

from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

import pgnss_graph as pg
from pgnss_graph.config import RunConfig
from pgnss_graph.datasets.ros_messages import unix_ns_to_gps
from pgnss_graph.errors import InputFileError
from tests.conftest import data_path


def _config(**lidar) -> RunConfig:
    d = data_path("gsi-static-2005")
    return RunConfig.model_validate({
        "name": "align", "methods": ["wls"], "plots": False,
        "dataset": {"kind": "rinex", "rover_obs": str(d / "07590920.05o"), "nav": [str(d / "07590920.05n")],
                    "systems": "G", "lidar": str(data_path("kitti-6-frames")), **lidar}})


@pytest.mark.realdata
def test_a_folder_without_absolute_time_is_refused():
    with pytest.raises(InputFileError, match="carry no absolute time.*lidar_start_utc"):
        pg.load_dataset(_config())


@pytest.mark.realdata
def test_a_folder_outside_the_gnss_span_is_refused():
    with pytest.raises(InputFileError, match=r"LiDAR frames 2021-05-17 .* UTC do not overlap the GNSS "
                                             r"epochs 2005-04-01 23:59:47 - 2005-04-02 00:59:17 UTC \(07590920.05o\)"):
        pg.load_dataset(_config(lidar_start_utc="2021-05-17T02:31:00Z"))


@pytest.mark.realdata
def test_a_folder_with_a_start_time_lines_up():
    obs_start = datetime(2005, 4, 2, 0, 0, 0, tzinfo=timezone.utc)  # the RINEX's first epoch (GPS time)
    start = obs_start + timedelta(minutes=10)
    ds = pg.load_dataset(_config(lidar_start_utc=start.isoformat()))
    t_gnss = ds.gnss().t_s
    frames = [e for e in ds.events(imu=False) if type(e).__name__ == "LidarEvent"]
    assert len(frames) == 6
    t = np.array([f.t_s for f in frames])
    assert np.allclose(np.diff(t), 0.1, atol=1e-6)
    assert t_gnss[0] <= t[0] <= t_gnss[-1]
    assert t[0] == pytest.approx(unix_ns_to_gps(int(start.timestamp() * 1e9)), abs=1e-6)


def test_leap_seconds_follow_the_date():
    from pgnss_graph.datasets.ros_messages import gps_minus_utc_s, gps_to_unix_ns

    def unix(*ymd):
        return datetime(*ymd, tzinfo=timezone.utc).timestamp()

    assert gps_minus_utc_s(unix(2005, 4, 2)) == 13 and gps_minus_utc_s(unix(2006, 1, 1)) == 14
    assert gps_minus_utc_s(unix(2016, 12, 31)) == 17 and gps_minus_utc_s(unix(2021, 5, 17)) == 18
    # the RINEX epoch 2005-04-02 00:00:00 GPS is 2005-04-01 23:59:47 UTC
    gps = unix(2005, 4, 2) - 315964800
    assert gps_to_unix_ns(gps) == int(unix(2005, 4, 1, 23, 59, 47)) * 10**9
