"""KML/KMZ extruded buildings: the real TST model read against its own coordinates, and bad files."""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest

from pgnss_graph.citymodel.kml import read_kml
from pgnss_graph.errors import InputFileError
from pgnss_graph.frames import EnuFrame, ecef_to_geodetic
from tests.conftest import data_path

# the road in TST East (PROVENANCE: truth 2.1-5.9 m ellipsoidal on the car roof)
FRAME = EnuFrame.at_geodetic(np.deg2rad(22.2990), np.deg2rad(114.1780), 1.0)


@pytest.fixture
def tst_kml():
    return data_path("hk-tst-20210517", "demo_HK_TST_fix.kml")


def test_tst_model_reads_39_blocks_with_their_roofs(tst_kml):
    fps = read_kml(tst_kml, FRAME)
    assert len(fps) == 39
    text = tst_kml.read_text()
    # b17 as the file writes it: a ring at 58 m (absolute: ellipsoidal, as the authors read it)
    block = re.search(r"<name>b17</name>.*?<coordinates>(.*?)</coordinates>", text, re.S).group(1).split()
    lonlat = np.array([[float(v) for v in t.split(",")[:2]] for t in block])
    b17 = next(f for f in fps if f.ident == "b17")
    assert len(b17.xy_m) == len(lonlat) - 1
    # each ENU vertex back to geodetic at the roof height: the file's coordinates to 1 mm
    up = FRAME.R_enu_ecef.T
    for xy in b17.xy_m:
        e = np.array([xy[0], xy[1], b17.top_m])
        lat, lon, h = ecef_to_geodetic(FRAME.origin_ecef_m + up @ e)
        d = np.min(np.hypot(np.rad2deg(lon) - lonlat[:, 0], np.rad2deg(lat) - lonlat[:, 1]))
        assert d * 111_000 < 1e-3
        assert h == pytest.approx(58.0, abs=0.05)
    tops = sorted({round(f.top_m + 1.0) for f in fps})  # the frame is at h = 1 m
    assert tops[0] == 18 and tops[-1] == 118
    # walls go below the road: 10 m under the lower of the frame origin and the lowest roof
    assert all(f.base_m == pytest.approx(-10.0, abs=0.05) for f in fps)


def test_tst_model_on_a_given_ground(tst_kml):
    fps = read_kml(tst_kml, FRAME, ground_height_m=3.0)
    assert all(f.base_m == pytest.approx(2.0, abs=0.05) for f in fps)


def _kml(body: str) -> str:
    return f'<?xml version="1.0"?><kml xmlns="http://www.opengis.net/kml/2.2"><Document>{body}</Document></kml>'


def _pm(name: str, coords: str, mode: str = "relativeToGround", geom: str = "Polygon") -> str:
    inner = f"<coordinates>{coords}</coordinates>"
    g = (f"<Polygon><extrude>1</extrude><altitudeMode>{mode}</altitudeMode><outerBoundaryIs><LinearRing>"
         f"{inner}</LinearRing></outerBoundaryIs></Polygon>" if geom == "Polygon"
         else f"<{geom}><altitudeMode>{mode}</altitudeMode>{inner}</{geom}>")
    return f"<Placemark><name>{name}</name>{g}</Placemark>"


SQUARE = "114.178,22.299,{h} 114.1781,22.299,{h} 114.1781,22.2991,{h} 114.178,22.2991,{h} 114.178,22.299,{h}"


def test_polygon_relative_to_ground_and_kmz(tmp_path):
    doc = _kml(_pm("tower", SQUARE.format(h=30)) + "<Folder>" + _pm("low", SQUARE.format(h=8)) + "</Folder>")
    f = tmp_path / "city.kml"
    f.write_text(doc)
    a = read_kml(f, FRAME, ground_height_m=4.0)
    assert [x.ident for x in a] == ["tower", "low"]
    assert a[0].base_m == pytest.approx(3.0, abs=0.05) and a[0].height_m == pytest.approx(30.0, abs=1e-6)
    assert a[0].area_m2 == pytest.approx(10.3 * 11.1, rel=0.02)  # 1e-4 deg square at 22.3 N
    kmz = tmp_path / "city.kmz"
    with zipfile.ZipFile(kmz, "w") as z:
        z.writestr("doc.kml", doc)
    b = read_kml(kmz, FRAME, ground_height_m=4.0)
    assert np.allclose(a[0].xy_m, b[0].xy_m)


@pytest.mark.parametrize("content, match", [
    (_kml(""), "no buildings"),
    (_kml(_pm("b1", "114.178,22.299,30 114.1781,22.299,30 114.1781,22.2991,30", "absolute", "LineString")),
     "'b1': the LineString does not close"),
    (_kml(_pm("b2", SQUARE.format(h=0))), "'b2': roof at .* is not above its base"),
    (_kml(_pm("b3", SQUARE.format(h=-5))), "'b3': roof at .* is not above its base"),
    (_kml(_pm("b4", SQUARE.format(h=20), "clampToGround")), "'b4': clampToGround ring has no height"),
    (_kml(_pm("b5", "114.178,22.299,a 114.1781,22.299,1 114.1781,22.2991,1 114.178,22.299,1")),
     "'b5': coordinate '114.178,22.299,a' is not lon,lat"),
    (_kml(_pm("b6", SQUARE.format(h=20).replace("22.2991", "95.0"))), "'b6': a longitude/latitude outside"),
    ("<kml><Document>", "not valid XML"),
    ("<gml/>", "not a KML file"),
])
def test_bad_kml_is_named(tmp_path, content, match):
    f = tmp_path / "bad.kml"
    f.write_text(content)
    with pytest.raises(InputFileError, match=match) as e:
        read_kml(f, FRAME, ground_height_m=4.0)
    assert e.value.path == f


@pytest.mark.realdata
def test_a_rinex_data_set_takes_the_kml_as_its_city_model(tst_kml):
    import pgnss_graph as pg
    from pgnss_graph.config import RunConfig

    d = data_path("hk-tst-20210517")
    cfg = RunConfig.model_validate({
        "name": "tst21", "methods": ["wls"], "plots": False,
        "dataset": {"kind": "rinex", "rover_obs": str(d / "20210517.light-urban.tste.ublox.m8t.GC.obs"),
                    "nav": [str(d / "hksc137c.nav")], "systems": "GC", "city_model": str(tst_kml),
                    "enu_origin": [22.2990, 114.1780, 1.0], "city_ground_height_m": 1.0}})
    ds = pg.load_dataset(cfg)
    assert len(ds.footprints) == 39
    assert all(f.base_m == pytest.approx(0.0, abs=0.05) for f in ds.footprints)
