"""RINEX navigation reader: merging, time systems, bad input."""

import numpy as np
import pytest

from pgnss_graph.errors import RinexError
from pgnss_graph.gnss.rinex import read_nav, read_navs
from pgnss_graph.gnss.time import civil_to_gps
from tests.conftest import data_path


@pytest.mark.realdata
def test_beidou_times_are_converted_to_gpst():
    nav = read_nav(data_path("hk-tst-20190428", "hksc1180.19b"))
    i = int(np.nonzero(nav.eph.sat == "C01")[0][0])
    # Record: toc 2019-04-27 23:00:00 BDT, toe 601200 s of BDT week 694.
    week, tow = civil_to_gps(2019, 4, 27, 23, 0, 0.0)
    assert nav.eph.toc_week[i] == week and nav.eph.toc_tow_s[i] == tow + 14.0
    assert nav.eph.toe_week[i] == 694 + 1356 and nav.eph.toe_tow_s[i] == 601214.0
    assert nav.eph.toe_sow[i] == 601200.0  # the broadcast value, BDT
    assert nav.iono["BDS"][0][0] == pytest.approx(9.3132e-09)


@pytest.mark.realdata
def test_merging_drops_duplicates_and_reads_all_systems():
    a = data_path("hk-klt-20210610", "hksc1610.nav")
    one = read_navs([a])
    twice = read_navs([a, a])
    assert len(twice.eph) == len(one.eph)
    assert set(np.unique(one.eph.system)) == {"G", "E", "C"} and one.n_glonass > 0
    assert "GPS" in one.iono
    per_sys = read_navs([data_path("hk-klt-20210610", f"hksc161d.21{x}") for x in "nflg"])
    assert set(np.unique(per_sys.eph.system)) == {"G", "E", "C"}


@pytest.mark.realdata
def test_rinex2_gps_nav_and_iono():
    nav = read_nav(data_path("gsi-static-2005", "07590920.05n"))
    assert len(nav.eph) > 100 and set(np.unique(nav.eph.system)) == {"G"}
    alpha, beta = nav.iono["GPS"]
    assert alpha[0] == pytest.approx(1.118e-08) and beta[0] == pytest.approx(8.806e04)
    assert nav.leap_seconds == 13


def test_garbled_and_truncated_nav_records(tmp_path):
    src = data_path("gsi-static-2005", "07590920.05n").read_text().splitlines(keepends=True)
    hdr_end = next(i for i, ln in enumerate(src) if "END OF HEADER" in ln) + 1
    body = src[hdr_end:hdr_end + 16]  # two records
    garbled = list(body)
    garbled[10] = garbled[10][:10] + "#garbage#" + garbled[10][19:]
    p = tmp_path / "bad.05n"
    p.write_text("".join(src[:hdr_end] + garbled))
    nav = read_nav(p)
    assert len(nav.eph) == 1 and any("bad.05n:" in w and "garbled" in w for w in nav.warnings)
    with pytest.raises(RinexError, match=r"bad\.05n:\d+: garbled navigation record"):
        read_nav(p, strict=True)
    q = tmp_path / "cut.05n"
    q.write_text("".join(src[:hdr_end] + body[:12]))
    nav = read_nav(q)
    assert len(nav.eph) == 1 and any("truncated" in w for w in nav.warnings)


def test_obs_file_given_as_nav(tmp_path):
    p = tmp_path / "x.nav"
    p.write_text("     3.04           OBSERVATION DATA    M                   RINEX VERSION / TYPE\n"
                 "                                                            END OF HEADER\n")
    with pytest.raises(RinexError, match="not a navigation file"):
        read_nav(p)
