"""RINEX observation reader: real files against RTKLIB's reader, and bad input."""

import numpy as np
import pytest

from pgnss_graph.errors import RinexError
from pgnss_graph.gnss.rinex import read_obs
from tests.conftest import data_path

HEADER_V3 = """\
     3.04           OBSERVATION DATA    M: Mixed            RINEX VERSION / TYPE
test                                    20240101 000000 UTC PGM / RUN BY / DATE
 -2419215.8865  5385498.5603  2405403.6314                  APPROX POSITION XYZ
G    4 C1C L1C D1C S1C                                      SYS / # / OBS TYPES
C    4 C2I L2I D2I S2I                                      SYS / # / OBS TYPES
                                                            END OF HEADER
"""


def _v3_epoch(sec: float, sats: list[tuple[str, float]]) -> str:
    lines = [f"> 2019 04 28 12 44{sec:11.7f}  0{len(sats):3d}"]
    for sat, pr in sats:
        lines.append(f"{sat}{pr:14.3f}  {113512506.876:14.3f}8 {445.146:14.3f}  {27.0:14.3f}  ")
    return "\n".join(lines) + "\n"


def _write(tmp_path, text: str, name: str = "t.obs", newline: str = "\n"):
    p = tmp_path / name
    p.write_bytes(text.replace("\n", newline).encode())
    return p


def test_v3_synthetic_values_and_crlf(tmp_path):
    text = HEADER_V3 + _v3_epoch(33.997, [("G 2", 21600712.022), ("C14", 23456789.125)]) \
        + _v3_epoch(34.997, [("G02", 21600912.5)])
    for nl in ("\n", "\r\n"):
        obs = read_obs(_write(tmp_path, text, newline=nl))
        assert obs.n_epochs == 2 and obs.n_records == 3
        assert obs.rec_sat.tolist() == ["G02", "C14", "G02"]
        assert obs.values["C1C"][0] == 21600712.022
        assert obs.values["C2I"][1] == 23456789.125
        assert np.isnan(obs.values["C2I"][0]) and np.isnan(obs.values["C1C"][1])
        assert obs.lli["L1C"][0] == 8
        assert obs.epoch_tow_s[0] == pytest.approx(45873.997, abs=1e-9)
        assert obs.header.approx_pos_ecef_m[0] == -2419215.8865


def test_garbled_field_is_reported_with_line_and_dropped(tmp_path, caplog):
    text = HEADER_V3 + _v3_epoch(33.997, [("G02", 21600712.022), ("G05", 22000000.0)])
    bad = text.replace("22000000.000", "22000x00.000")
    p = _write(tmp_path, bad)
    obs = read_obs(p)
    assert obs.rec_sat.tolist() == ["G02"]
    assert any(f"{p}:9:" in w and "garbled field C1C of G05" in w for w in obs.warnings)
    with pytest.raises(RinexError, match=r"t\.obs:9: garbled field C1C of G05"):
        read_obs(p, strict=True)


def test_truncated_file_is_reported(tmp_path):
    text = HEADER_V3 + _v3_epoch(33.997, [("G02", 21600712.022), ("G05", 22000000.0)])
    cut = text[: text.rindex("G05") + 10]  # ends mid-line, mid-field
    obs = read_obs(_write(tmp_path, cut))
    assert obs.rec_sat.tolist() == ["G02"]
    assert any("truncated" in w for w in obs.warnings)
    # An epoch announcing more satellites than it holds.
    short = HEADER_V3 + _v3_epoch(33.997, [("G02", 21600712.022)]).replace("  0  1", "  0  3")
    obs = read_obs(_write(tmp_path, short, "s.obs"))
    assert obs.n_records == 1 and any("announces 3 satellites" in w for w in obs.warnings)


@pytest.mark.parametrize("version_line, message", [
    ("     4.00           OBSERVATION DATA    M                   RINEX VERSION / TYPE\n",
     "unsupported RINEX version 4.00"),
    ("     3.04           NAVIGATION DATA     M                   RINEX VERSION / TYPE\n",
     "not an observation file"),
    ("hello\n", "not a 'RINEX VERSION / TYPE' header line"),
])
def test_bad_headers(tmp_path, version_line, message):
    text = version_line + HEADER_V3.split("\n", 1)[1]
    with pytest.raises(RinexError, match=message):
        read_obs(_write(tmp_path, text))


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(RinexError, match="file not found"):
        read_obs(tmp_path / "nope.obs")
    with pytest.raises(RinexError, match="empty"):
        read_obs(_write(tmp_path, ""))
    with pytest.raises(RinexError, match="END OF HEADER"):
        read_obs(_write(tmp_path, HEADER_V3.replace("END OF HEADER", "COMMENT      ")))


def test_time_going_backwards_is_an_error(tmp_path):
    text = HEADER_V3 + _v3_epoch(34.0, [("G02", 2.1e7)]) + _v3_epoch(33.0, [("G02", 2.1e7)])
    with pytest.raises(RinexError, match="increasing time order"):
        read_obs(_write(tmp_path, text))


def _rtklib_records(path):
    pyrtklib = pytest.importorskip("pyrtklib")
    obs, nav, sta = pyrtklib.obs_t(), pyrtklib.nav_t(), pyrtklib.sta_t()
    assert pyrtklib.readrnx(str(path), 1, "", obs, nav, sta) == 1
    out = {}
    for i in range(obs.n):
        d = obs.data[i]
        sid = pyrtklib.Arr1Dchar(8)
        pyrtklib.satno2id(d.sat, sid)
        week = pyrtklib.Arr1Dint(1)
        tow = pyrtklib.time2gpst(d.time, week)
        out[(round(tow, 4), sid[0])] = (d.P[0], d.L[0])
    return out


@pytest.mark.realdata
@pytest.mark.parametrize("rel, code, phase", [
    (("hk-tst-20190428", "COM3_190428_124409.obs"), "C1C", "L1C"),
    (("gsi-static-2005", "07590920.05o"), "C1C", "L1C"),
    (("japan-static-2024", "rover.obs"), "C1C", "L1C"),
])
def test_real_files_agree_with_rtklib_reader(rel, code, phase):
    path = data_path(*rel)
    obs = read_obs(path)
    ref = _rtklib_records(path)
    assert obs.n_records == len(ref)
    n_cmp = 0
    for r in np.nonzero(obs.rec_system == "G")[0]:
        key = (round(float(obs.epoch_tow_s[obs.rec_epoch[r]]), 4), str(obs.rec_sat[r]))
        pr_ref, cp_ref = ref[key]
        if pr_ref != 0.0 and np.isfinite(obs.values[code][r]):
            assert obs.values[code][r] == pr_ref
            if cp_ref != 0.0:
                assert obs.values[phase][r] == cp_ref
            n_cmp += 1
    assert n_cmp > 900


@pytest.mark.realdata
def test_tst_file_facts():
    obs = read_obs(data_path("hk-tst-20190428", "COM3_190428_124409.obs"))
    assert obs.n_epochs == 1760 and not obs.warnings
    frac = obs.epoch_tow_s - np.round(obs.epoch_tow_s)
    assert np.any(np.abs(frac + 0.003) < 1e-6)  # the .997 tags
    assert obs.header.obs_types["C"] == ["C2I", "L2I", "D2I", "S2I"]


@pytest.mark.realdata
def test_rinex2_event_records_are_skipped():
    obs = read_obs(data_path("gsi-static-2005", "07590920.05o"))
    # The file has three 'RINEX FILE SPLICE' event records (flag 4, blank date).
    assert obs.n_epochs == 120 and not obs.warnings
    assert set(obs.values) == {"L1C", "C1C", "L2W", "C2W"}


@pytest.mark.realdata
def test_rinex302_beidou_b1_is_renamed():
    # hksc161d.21? are RINEX 3.02 nav; the 3.02 obs case: TST is 3.03 and already says C2I, so
    # build a 3.02 header from it.
    src = data_path("hk-tst-20190428", "COM3_190428_124409.obs").read_text()
    text = src.replace("     3.03           OBSERVATION", "     3.02           OBSERVATION", 1)
    text = text.replace("C    4 C2I L2I D2I S2I", "C    4 C1I L1I D1I S1I", 1)
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "v302.obs"
        p.write_text(text)
        obs = read_obs(p)
    assert obs.header.obs_types["C"] == ["C2I", "L2I", "D2I", "S2I"]


@pytest.mark.realdata
@pytest.mark.parametrize("field", ["     2   ", "     2.00", "     2.01"])
def test_rinex_2_without_a_minor_version_reads_like_2_10(tmp_path, field):
    """IGS broadcast files carry the version "     2" (or 2.00): RTKLIB reads them, so do we."""
    from pgnss_graph.gnss.rinex import read_nav

    d = data_path("gsi-static-2005")
    for name, read in (("07590920.05o", read_obs), ("07590920.05n", read_nav)):
        text = (d / name).read_text()
        assert text.startswith("     2.10")
        p = tmp_path / name
        p.write_text(field + text[9:])
        a, b = read(d / name), read(p)
        if read is read_obs:
            assert b.header.version < 3.0 and b.n_epochs == a.n_epochs == 120
            assert b.rec_sat.tolist() == a.rec_sat.tolist()
            for code, v in a.values.items():
                assert np.array_equal(b.values[code], v, equal_nan=True), code
        else:
            assert b.eph.sat.tolist() == a.eph.sat.tolist() and b.eph.sat.size > 0
            for k, v in a.eph.cols.items():
                assert np.array_equal(b.eph.cols[k], v, equal_nan=True), k
            assert b.iono.keys() == a.iono.keys()
