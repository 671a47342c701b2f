"""GeoJSON footprints: a write/read round trip, and every kind of bad file giving an
InputFileError that names the file (and the feature), as documented in citymodel.footprints."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from pgnss_graph.citymodel.footprints import (Footprint, read_geojson, rectangle, signed_area,
                                              write_geojson)
from pgnss_graph.errors import InputFileError
from pgnss_graph.frames import EnuFrame, ecef_to_geodetic

FRAME = EnuFrame.at_geodetic(np.deg2rad(22.2988), np.deg2rad(114.1722), 5.0)
SQUARE = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [0.0, 0.0]]


def _feature(coords=None, props=None, gtype="Polygon", ident="b1"):
    geom = {"type": gtype, "coordinates": [SQUARE] if coords is None else coords}
    return {"type": "Feature", "id": ident, "properties": {"height_m": 12.0} if props is None else props,
            "geometry": geom}


def _write(tmp_path, features, local=True, name="city.geojson"):
    doc = {"type": "FeatureCollection", "features": features}
    if local:
        doc["crs"] = "local_enu"
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def _raises(p, match, ident=None, **kw):
    with pytest.raises(InputFileError, match=match) as ei:
        read_geojson(p, **kw)
    msg = str(ei.value)
    assert ei.value.path == p and msg.startswith(str(p))
    if ident is not None:
        assert f"feature {ident}" in msg
    return msg


# -- good files --------------------------------------------------------------------------------

def test_round_trip_through_wgs84_keeps_geometry_and_heights(tmp_path):
    fps = [Footprint(rectangle(30.0, -20.0, 40.0, 12.0, 0.3), 0.0, 35.5, "a"),
           Footprint(np.array([[0, 0], [25, 0], [25, 8], [8, 8], [8, 30], [0, 30]], float), 2.0, 20.0,
                     "L", kind="podium")]
    p = write_geojson(tmp_path / "city.geojson", fps, FRAME, origin_height_m=5.0)
    doc = json.loads(p.read_text())
    ring = np.array(doc["features"][0]["geometry"]["coordinates"][0])
    assert np.allclose(ring[0], ring[-1])                          # RFC 7946: closed rings
    lat, lon, _ = ecef_to_geodetic(FRAME.to_ecef(np.array([30.0, -20.0, 0.0])))
    assert ring[:-1].mean(axis=0) == pytest.approx([np.rad2deg(lon), np.rad2deg(lat)], abs=1e-8)
    back = read_geojson(p, FRAME)
    assert [f.ident for f in back] == ["a", "L"] and back[1].kind == "podium"
    for a, b in zip(fps, back):
        assert b.xy_m == pytest.approx(a.xy_m, abs=1e-3)  # 9 decimals of a degree: 0.1 mm
        assert (b.base_m, b.top_m) == pytest.approx((a.base_m, a.top_m), abs=0.01)


def test_local_clockwise_polygon_is_reoriented_and_other_height_keys_are_read(tmp_path):
    cw = SQUARE[::-1]
    p = _write(tmp_path, [_feature([cw], {"height": "12 m"}, ident="h"),
                          _feature(None, {"building:height": "40 ft"}, ident="ft"),
                          _feature(None, {"building:levels": 4}, ident="lv"),
                          _feature([[SQUARE]], {"height_m": 9, "base_m": -1.5}, "MultiPolygon", "mp")])
    f = read_geojson(p)
    assert signed_area(f[0].xy_m) == pytest.approx(100.0)
    assert [x.height_m for x in f] == pytest.approx([12.0, 40 * 0.3048, 12.0, 9.0])
    assert f[3].base_m == -1.5 and f[3].top_m == 7.5


def test_multipolygon_parts_get_their_own_identifiers(tmp_path):
    far = [[[x + 50.0, y] for x, y in SQUARE]]
    p = _write(tmp_path, [_feature([[SQUARE], far], gtype="MultiPolygon", ident="m")])
    f = read_geojson(p)
    assert [x.ident for x in f] == ["m", "m.1"] and f[1].xy_m[:, 0].min() == 50.0


def test_empty_feature_collection_is_an_empty_map(tmp_path):
    assert read_geojson(_write(tmp_path, [])) == []


# -- bad files ---------------------------------------------------------------------------------

def test_empty_file(tmp_path):
    p = tmp_path / "city.geojson"
    p.write_text("")
    _raises(p, "file is empty")
    p.write_text("  \n\n")
    _raises(p, "file is empty")


def test_missing_file_and_directory(tmp_path):
    _raises(tmp_path / "nope.geojson", "file not found")
    d = tmp_path / "dir.geojson"
    d.mkdir()
    _raises(d, "directory")


def test_invalid_json_names_the_line(tmp_path):
    p = tmp_path / "city.geojson"
    p.write_text('{"type": "FeatureCollection",\n "features": [\n  {"type": "Feature",, }]}')
    with pytest.raises(InputFileError, match="not valid JSON") as ei:
        read_geojson(p)
    assert ei.value.line == 3 and str(ei.value).startswith(f"{p}:3:")


@pytest.mark.parametrize("doc", [[1, 2, 3], {"type": "Feature"}, {"features": "none"}, "text"])
def test_json_that_is_not_a_feature_collection(tmp_path, doc):
    p = tmp_path / "city.geojson"
    p.write_text(json.dumps(doc))
    _raises(p, "not a GeoJSON FeatureCollection")


def test_lonlat_file_needs_a_frame(tmp_path):
    p = _write(tmp_path, [_feature()], local=False)
    _raises(p, "need an ENU frame")


def test_polygon_that_is_not_closed_is_an_error(tmp_path):
    p = _write(tmp_path, [_feature([SQUARE[:-1]], ident="open1")])
    msg = _raises(p, "not closed", "open1")
    assert "first and last positions differ" in msg
    # an open triangle (3 positions) is reported as open too, not as too short
    _raises(_write(tmp_path, [_feature([SQUARE[:3]], ident="t")]), "not closed", "t")


def test_too_few_vertices(tmp_path):
    p = _write(tmp_path, [_feature([[[0, 0], [1, 0], [0, 0]]], ident="sliver")])
    _raises(p, "at least 3 distinct vertices", "sliver")


def test_collinear_ring_has_no_area(tmp_path):
    # four distinct positions on a line: a closed ring of zero area cannot be a building
    p = _write(tmp_path, [_feature([[[0, 0], [1, 0], [2, 0], [3, 0], [0, 0]]], ident="line")])
    _raises(p, "has no area", "line")


@pytest.mark.parametrize("gtype, coords", [
    ("Point", [0.0, 0.0]),
    ("LineString", [[0, 0], [10, 0]]),
    ("MultiPoint", [[0, 0], [1, 1]]),
    ("GeometryCollection", None),
])
def test_non_polygon_geometries_are_errors(tmp_path, gtype, coords):
    f = _feature(coords, gtype=gtype, ident="g7")
    if coords is None:
        f["geometry"] = {"type": "GeometryCollection", "geometries": []}
    msg = _raises(_write(tmp_path, [_feature(ident="ok"), f]), "is not a Polygon", "g7")
    assert repr(gtype) in msg


def test_geometry_checked_before_height(tmp_path):
    # a point without a height is reported for its geometry, the real problem
    p = _write(tmp_path, [_feature([0, 0], {}, "Point", "poi")])
    _raises(p, "is not a Polygon", "poi")


def test_missing_geometry(tmp_path):
    f = _feature(ident="nogeom")
    f["geometry"] = None
    _raises(_write(tmp_path, [f]), "has no geometry", "nogeom")


@pytest.mark.parametrize("coords", [[], [[]], [[["a", "b"], [1, 0], [1, 1], ["a", "b"]]],
                                    [[[0, 0], [1], [1, 1], [0, 0]]], [[[0, 0], [1, None], [1, 1], [0, 0]]]])
def test_malformed_coordinates(tmp_path, coords):
    p = _write(tmp_path, [_feature(coords, ident="bad")])
    _raises(p, "coordinates", "bad")


def test_feature_that_is_not_an_object(tmp_path):
    _raises(_write(tmp_path, [_feature(), 42]), "feature 1 is not a GeoJSON Feature")


def test_feature_without_height_is_an_error_naming_it(tmp_path):
    p = _write(tmp_path, [_feature(ident="tall"), _feature(props={"name": "x"}, ident="noh")])
    msg = _raises(p, "has no height", "noh")
    assert "height_m" in msg


def test_feature_without_height_takes_a_configured_default_with_a_warning(tmp_path, caplog):
    feats = [_feature(ident="with")] + [_feature(props={}, ident=f"n{k}") for k in range(12)]
    p = _write(tmp_path, feats)
    with caplog.at_level(logging.WARNING, logger="pgnss_graph.citymodel.footprints"):
        f = read_geojson(p, default_height_m=9.0)
    assert [x.height_m for x in f] == [12.0] + [9.0] * 12
    warn = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warn) == 1                          # one warning for the file, not one per feature
    assert str(p) in warn[0] and "12 feature(s)" in warn[0] and "n0" in warn[0] and "..." in warn[0]
    with pytest.raises(ValueError, match="positive"):
        read_geojson(p, default_height_m=0.0)


def test_no_warning_when_every_feature_has_a_height(tmp_path, caplog):
    with caplog.at_level(logging.WARNING):
        read_geojson(_write(tmp_path, [_feature()]), default_height_m=9.0)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


@pytest.mark.parametrize("props, key", [({"height_m": "tall"}, "height_m"), ({"height_m": -3}, "height_m"),
                                        ({"height_m": 0}, "height_m"), ({"height": "10-12"}, "height"),
                                        ({"building:levels": "many"}, "building:levels"),
                                        ({"building:levels": 0}, "building:levels")])
def test_height_that_is_not_a_positive_length(tmp_path, props, key):
    # present but unusable is an error even with a default: the file says something wrong
    p = _write(tmp_path, [_feature(props=props, ident="hx")])
    msg = _raises(p, "is not a positive", "hx", default_height_m=10.0)
    assert key in msg


def test_bad_base(tmp_path):
    p = _write(tmp_path, [_feature(props={"height_m": 10, "base_m": "ground"}, ident="bb")])
    _raises(p, "base_m 'ground' is not a number", "bb")


@pytest.mark.parametrize("ring", [
    [[0, 0], [10, 10], [10, 0], [0, 10], [0, 0]],  # bow-tie
    [[0, 0], [20, 0], [20, 10], [10, 10], [10, -5], [5, -5], [5, 10], [0, 10], [0, 0]],  # crossing loop
])
def test_self_intersecting_footprint_is_an_error_naming_the_building(tmp_path, ring):
    p = _write(tmp_path, [_feature(), _feature([ring], ident="bowtie")])
    msg = _raises(p, "outline crosses itself at", "bowtie")
    assert "b1" not in msg
    # the same outline in WGS-84: the place is given in the file's lon/lat
    lonlat = [[114.17 + 1e-4 * x, 22.30 + 1e-4 * y] for x, y in ring]
    q = _write(tmp_path, [_feature([lonlat], ident="bowtie")], local=False, name="ll.geojson")
    frame = EnuFrame.at_geodetic(np.deg2rad(22.30), np.deg2rad(114.17), 0.0)
    assert "at (114.17" in _raises(q, "crosses itself", "bowtie", frame=frame)
