"""OpenStreetMap buildings: the Helsinki extract against an independent pyosmium pass over the
same file (and its PROVENANCE facts), height-tag parsing against explicit values, hand-written
OSM XML with known geometry, and files that are not OSM data."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.citymodel.footprints import FOOT_M, INCH_M, LEVEL_HEIGHT_M, parse_length_m, signed_area
from pgnss_graph.citymodel.osm import building_height_m, read_osm_buildings
from pgnss_graph.errors import InputFileError
from pgnss_graph.frames import EnuFrame, ecef_to_geodetic
from tests.conftest import data_path

# WGS-84, for the independent local projection below
A_WGS84 = 6378137.0
E2_WGS84 = 6.69437999014e-3

# Header bounding box of the extract (PROVENANCE.md)
BBOX_LON = (24.9351762, 24.9534145)
BBOX_LAT = (60.1641550, 60.1791130)


def _frame() -> EnuFrame:
    return EnuFrame.at_geodetic(np.deg2rad(np.mean(BBOX_LAT)), np.deg2rad(np.mean(BBOX_LON)), 0.0)


def _local_area_m2(lat_deg: np.ndarray, lon_deg: np.ndarray) -> float:
    """Area of a small lon/lat polygon by an equirectangular projection at its own centroid with
    the ellipsoid's radii of curvature (no ECEF, no ENU rotation: independent of frames.py)."""
    lat0 = np.deg2rad(np.mean(lat_deg))
    w = np.sqrt(1.0 - E2_WGS84 * np.sin(lat0) ** 2)
    n_rad = A_WGS84 / w                      # prime vertical
    m_rad = A_WGS84 * (1.0 - E2_WGS84) / w ** 3  # meridian
    x = n_rad * np.cos(lat0) * np.deg2rad(lon_deg - np.mean(lon_deg))
    y = m_rad * np.deg2rad(lat_deg - np.mean(lat_deg))
    return abs(0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))


def _tag_height(tags: dict, default_m: float = 10.0) -> tuple[float, float, str]:
    """Expected (base, top, source) for the tag forms present in this extract (plain numbers and
    '12.13 m'), written independently of the reader."""
    def num(v):
        return None if v is None else float(v.replace("m", "").strip())
    base = num(tags.get("min_height"))
    if base is None:
        base = 3.0 * num(tags["building:min_level"]) if "building:min_level" in tags else 0.0
    if tags.get("height") is not None and num(tags["height"]) > base:
        return base, num(tags["height"]), "height"
    if tags.get("building:levels") is not None and float(tags["building:levels"]) > 0:
        lv = float(tags["building:levels"]) + float(tags.get("roof:levels", 0))
        return base, base + 3.0 * lv, "building:levels"
    return base, base + default_m, "default"


@pytest.fixture(scope="module")
def helsinki():
    """The reader's result, and what an independent pyosmium handler finds in the same file."""
    import osmium

    path = data_path("helsinki-osm", "Helsinki.osm.pbf")

    class Raw(osmium.SimpleHandler):
        def __init__(self):
            super().__init__()
            self.ways, self.rels, self.member_ways = {}, {}, {}
            self.all_way_ok = {}

        def way(self, w):
            ok = all(n.location.valid() for n in w.nodes)
            self.all_way_ok[w.id] = ok
            if "building" in w.tags:
                self.ways[w.id] = dict(tags=dict(w.tags), closed=w.is_closed(), complete=ok,
                                       lat=np.array([n.location.lat if n.location.valid() else np.nan
                                                     for n in w.nodes]),
                                       lon=np.array([n.location.lon if n.location.valid() else np.nan
                                                     for n in w.nodes]))

        def relation(self, r):
            if "building" in r.tags:
                self.rels[r.id] = dict(tags=dict(r.tags),
                                       ways=[m.ref for m in r.members if m.type == "w"])

    raw = Raw()
    raw.apply_file(str(path), locations=True)
    frame = _frame()
    return read_osm_buildings(path, frame), raw, frame


@pytest.mark.realdata
def test_the_file_is_the_one_described_in_provenance(helsinki):
    _, raw, _ = helsinki
    assert len(raw.ways) == 433
    assert sum("building:levels" in w["tags"] for w in raw.ways.values()) == 144
    assert sum("height" in w["tags"] for w in raw.ways.values()) == 17


@pytest.mark.realdata
def test_every_complete_building_becomes_a_footprint_and_the_rest_are_reported(helsinki):
    b, raw, _ = helsinki
    complete_ways = {i for i, w in raw.ways.items() if w["closed"] and w["complete"]}
    complete_rels = {i for i, r in raw.rels.items()
                     if r["tags"].get("type") == "multipolygon"
                     and all(raw.all_way_ok.get(m, False) for m in r["ways"])}
    idents = {f.ident for f in b.footprints}
    assert len(idents) == len(b.footprints)                      # identifiers are unique
    assert {f"osm{i}" for i in complete_ways} <= idents
    assert len(b.footprints) == len(complete_ways) + len(complete_rels)  # one outer ring each here
    # what was dropped is listed with its reason: the ways cut by the extract's boundary
    cut = {i for i, w in raw.ways.items() if not w["complete"]}
    assert cut and {f"way {i}" for i in cut} == {s.split(":")[0] for s in b.skipped if s.startswith("way")}
    assert all("missing from the extract" in s for s in b.skipped if s.startswith("way"))
    assert len(b.skipped) == len(raw.ways) + len(raw.rels) - len(b.footprints)


@pytest.mark.realdata
def test_footprints_are_closed_counter_clockwise_and_inside_the_extract(helsinki):
    b, _, frame = helsinki
    for f in b.footprints:
        xy = f.xy_m
        assert xy.shape[0] >= 3 and np.isfinite(xy).all()
        assert not np.allclose(xy[0], xy[-1])     # stored without the closing vertex ...
        assert signed_area(xy) > 1.0              # ... counter-clockwise, non-degenerate (> 1 m^2)
        assert np.all(np.linalg.norm(np.diff(np.vstack([xy, xy[:1]]), axis=0), axis=1) > 0.0)
    enu = np.vstack([np.column_stack([f.xy_m, np.zeros(len(f.xy_m))]) for f in b.footprints])
    lat, lon, _ = ecef_to_geodetic(frame.to_ecef(enu))
    eps = 1e-7  # deg, ~1 cm
    assert BBOX_LAT[0] - eps <= np.rad2deg(lat).min() and np.rad2deg(lat).max() <= BBOX_LAT[1] + eps
    assert BBOX_LON[0] - eps <= np.rad2deg(lon).min() and np.rad2deg(lon).max() <= BBOX_LON[1] + eps


@pytest.mark.realdata
def test_way_areas_agree_with_an_independent_projection_of_the_raw_nodes(helsinki):
    b, raw, _ = helsinki
    by_id = {f.ident: f for f in b.footprints}
    n = 0
    for i, w in raw.ways.items():
        f = by_id.get(f"osm{i}")
        if f is None:
            continue
        ref = _local_area_m2(w["lat"][:-1], w["lon"][:-1])
        assert f.area_m2 == pytest.approx(ref, rel=2e-4, abs=0.05), f.ident
        n += 1
    assert n >= 380


@pytest.mark.realdata
def test_heights_follow_the_tags_and_the_source_counts_add_up(helsinki):
    b, raw, _ = helsinki
    by_id = {f.ident: f for f in b.footprints}
    assert all(f.height_m > 0 and f.top_m > f.base_m for f in b.footprints)
    assert sum(b.height_sources.values()) == len(b.footprints)
    expected = {"height": 0, "building:levels": 0, "default": 0}
    for i, w in raw.ways.items():
        f = by_id.get(f"osm{i}")
        if f is None:
            continue
        want = _tag_height(w["tags"])
        expected[want[2]] += 1
        assert (f.base_m, f.top_m) == pytest.approx(want[:2]), f.ident
    # relations carry their own tags (their ids may repeat way ids: match by tags' source only)
    for i, r in raw.rels.items():
        if f"osm{i}" in by_id and i not in raw.ways:
            expected[_tag_height(r["tags"])[2]] += 1
    assert b.height_sources == {k: v for k, v in expected.items() if v}
    assert b.height_sources["height"] == 16                     # 17 tagged, 1 cut by the extract
    assert b.height_sources["default"] > len(b.footprints) / 2  # most OSM buildings: no height


@pytest.mark.realdata
def test_ground_height_and_default_height_move_the_prisms(helsinki):
    _, _, frame = helsinki
    path = data_path("helsinki-osm", "Helsinki.osm.pbf")
    b = read_osm_buildings(path, frame, default_height_m=7.0, ground_height_m=20.0)
    # frame origin at 0 m ellipsoidal: ground 20 m above it
    assert min(f.base_m for f in b.footprints) == pytest.approx(20.0, abs=1e-6)
    ref = read_osm_buildings(path, frame)
    assert [f.base_m - 20.0 for f in b.footprints] == pytest.approx([f.base_m for f in ref.footprints], abs=1e-6)
    # the defaulted buildings (and only they) change height: 10 m -> 7 m
    changed = sum(not np.isclose(f.height_m, g.height_m) for f, g in zip(b.footprints, ref.footprints))
    assert changed == b.height_sources["default"] > 100
    assert all(np.isclose(f.height_m, 7.0) for f, g in zip(b.footprints, ref.footprints)
               if not np.isclose(f.height_m, g.height_m))


# -- height tags -------------------------------------------------------------------------------

@pytest.mark.parametrize("value, metres", [
    ("12", 12.0), ("12 m", 12.0), ("12.5m", 12.5), ("12,5", 12.5), ("12 metres", 12.0),
    ("40 ft", 40 * 0.3048), ("40'", 40 * 0.3048), ("40 feet", 40 * 0.3048),
    ("12'6\"", 12 * 0.3048 + 6 * 0.0254), (7, 7.0), (7.5, 7.5),
])
def test_lengths_with_units(value, metres):
    assert parse_length_m(value) == pytest.approx(metres, rel=1e-12)


@pytest.mark.parametrize("value", ["tall", "-3", "10-12", "12 km", "", None, True, float("nan"), -1.0])
def test_values_that_are_not_lengths(value):
    assert parse_length_m(value) is None


def test_unit_constants():
    assert FOOT_M == 0.3048 and INCH_M == 0.0254 and 12 * INCH_M == pytest.approx(FOOT_M)


@pytest.mark.parametrize("tags, base, top, source", [
    ({"height": "12 m"}, 0.0, 12.0, "height"),
    ({"height": "40 ft"}, 0.0, 12.192, "height"),
    ({"building:height": "21"}, 0.0, 21.0, "building:height"),
    ({"height": "70", "building:levels": "13"}, 0.0, 70.0, "height"),     # height wins
    ({"building:levels": "5"}, 0.0, 15.0, "building:levels"),
    ({"building:levels": "5", "roof:levels": "1"}, 0.0, 18.0, "building:levels"),
    ({"height": "tall", "building:levels": "4"}, 0.0, 12.0, "building:levels"),  # not a length
    ({"min_height": "16", "height": "18"}, 16.0, 18.0, "height"),
    ({"building:min_level": "2", "building:levels": "4"}, 6.0, 18.0, "building:levels"),
    ({"min_height": "20", "height": "18"}, 20.0, 30.0, "default"),         # top below base
    ({"building": "yes"}, 0.0, 10.0, "default"),
])
def test_building_height_from_tags(tags, base, top, source):
    assert LEVEL_HEIGHT_M == 3.0
    b, t, s = building_height_m(tags, default_height_m=10.0)
    assert (b, t, s) == (pytest.approx(base), pytest.approx(top), source)


# -- hand-written OSM XML ----------------------------------------------------------------------

def _osm_xml(frame: EnuFrame, ways: list[tuple[list[tuple[float, float]], dict, bool]]) -> str:
    """OSM XML with one node per vertex (ENU metres -> lat/lon) and one way per polygon."""
    nodes, wxml, nid = [], [], 1
    for wid, (xy, tags, close) in enumerate(ways, start=1):
        refs = []
        for x, y in xy:
            lat, lon, _ = ecef_to_geodetic(frame.to_ecef(np.array([x, y, 0.0])))
            nodes.append(f'<node id="{nid}" version="1" lat="{np.rad2deg(lat):.9f}" '
                         f'lon="{np.rad2deg(lon):.9f}"/>')
            refs.append(nid)
            nid += 1
        if close:
            refs.append(refs[0])
        nds = "".join(f'<nd ref="{r}"/>' for r in refs)
        tg = "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())
        wxml.append(f'<way id="{wid}" version="1">{nds}{tg}</way>')
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6" generator="test">\n'
            + "\n".join(nodes + wxml) + "\n</osm>\n")


def test_hand_written_osm_with_known_geometry_and_units(tmp_path):
    frame = _frame()
    rect_cw = [(0.0, 0.0), (0.0, 10.0), (20.0, 10.0), (20.0, 0.0)]        # clockwise, 200 m^2
    tri = [(50.0, 0.0), (80.0, 0.0), (50.0, 40.0)]                         # 600 m^2
    open_way = [(100.0, 0.0), (110.0, 0.0), (110.0, 10.0), (100.0, 10.0)]
    road = [(0.0, -20.0), (30.0, -20.0), (30.0, -25.0)]
    xml = _osm_xml(frame, [(rect_cw, {"building": "yes", "height": "40 ft"}, True),
                           (tri, {"building": "church", "building:levels": "3"}, True),
                           (open_way, {"building": "yes"}, False),
                           (road, {"highway": "residential"}, True)])
    p = tmp_path / "tiny.osm"
    p.write_text(xml)
    b = read_osm_buildings(p, frame)
    by_id = {f.ident: f for f in b.footprints}
    assert set(by_id) == {"osm1", "osm2"}
    r, t = by_id["osm1"], by_id["osm2"]
    # OSM stores 7 decimals of a degree (~1 cm): vertices within 2 cm, areas within 0.5 m^2
    assert signed_area(r.xy_m) == pytest.approx(200.0, abs=0.5)   # re-oriented counter-clockwise
    assert t.area_m2 == pytest.approx(600.0, abs=0.5)
    assert np.sort(r.xy_m[:, 0]) == pytest.approx([0, 0, 20, 20], abs=0.02)
    assert r.height_m == pytest.approx(40 * 0.3048) and t.height_m == pytest.approx(9.0)
    assert t.kind == "church"
    assert b.height_sources == {"height": 1, "building:levels": 1}
    assert b.skipped == ["way 3: way not closed"]


def test_osm_without_buildings_is_an_error_naming_the_file(tmp_path):
    frame = _frame()
    p = tmp_path / "roads.osm"
    p.write_text(_osm_xml(frame, [([(0, 0), (10, 0), (10, 5)], {"highway": "service"}, True)]))
    with pytest.raises(InputFileError, match="no building footprints") as ei:
        read_osm_buildings(p, frame)
    assert str(p) in str(ei.value)


@pytest.mark.parametrize("name, content", [
    ("garbage.osm.pbf", bytes(range(256)) * 8),
    ("empty.osm.pbf", b""),
    ("city.osm", b'{"type": "FeatureCollection", "features": []}'),
    ("notes.txt", b"hello\n"),
])
def test_files_that_are_not_osm_data_give_a_clear_error(tmp_path, name, content):
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(InputFileError, match="cannot read as OpenStreetMap data") as ei:
        read_osm_buildings(p, _frame())
    assert ei.value.path == p and str(p) in str(ei.value)


@pytest.mark.realdata
def test_a_truncated_pbf_gives_a_clear_error(tmp_path):
    src = data_path("helsinki-osm", "Helsinki.osm.pbf")
    p = tmp_path / "cut.osm.pbf"
    p.write_bytes(src.read_bytes()[:20000])
    with pytest.raises(InputFileError, match="cannot read as OpenStreetMap data") as ei:
        read_osm_buildings(p, _frame())
    assert str(p) in str(ei.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="not found") as ei:
        read_osm_buildings(tmp_path / "nope.osm.pbf", _frame())
    assert "nope.osm.pbf" in str(ei.value)


def test_a_self_intersecting_building_is_skipped_by_name(tmp_path):
    """libosmium keeps a bow-tie way as an area without rings: it is listed, not lost silently."""
    nodes = {1: (60.1700, 24.9400), 2: (60.1702, 24.9404), 3: (60.1700, 24.9404), 4: (60.1702, 24.9400),
             5: (60.1710, 24.9400), 6: (60.1710, 24.9404), 7: (60.1712, 24.9404), 8: (60.1712, 24.9400)}
    xml = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="test">']
    xml += [f' <node id="{k}" lat="{a}" lon="{b}" version="1"/>' for k, (a, b) in nodes.items()]
    for wid, refs in ((10, [1, 2, 3, 4, 1]), (11, [5, 6, 7, 8, 5])):
        xml.append(f' <way id="{wid}" version="1">' + "".join(f'<nd ref="{r}"/>' for r in refs)
                   + '<tag k="building" v="yes"/></way>')
    p = tmp_path / "bowtie.osm"
    p.write_text("\n".join(xml + ["</osm>"]) + "\n")
    frame = EnuFrame.at_geodetic(np.deg2rad(60.17), np.deg2rad(24.94), 20.0)
    b = read_osm_buildings(p, frame)
    assert [f.ident for f in b.footprints] == ["osm11"]
    assert any("osm10" in s and "crosses itself" in s for s in b.skipped), b.skipped
