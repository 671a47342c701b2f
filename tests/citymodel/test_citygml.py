"""CityGML: the real Berlin LoD2 tile against its own coordinates, and bad files."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pgnss_graph.citymodel.citygml import epsg_of, read_citygml
from pgnss_graph.errors import InputFileError
from pgnss_graph.frames import EnuFrame, geodetic_to_ecef
from tests.conftest import data_path

FRAME = EnuFrame.at_geodetic(np.deg2rad(52.5153), np.deg2rad(13.3716), 75.0)
N_BERLIN_M = 39.5  # DHHN2016 normal heights to WGS-84, about


@pytest.fixture(scope="module")
def berlin():
    return data_path("berlin-lod2-tile", "3890_5819.gml")


def _shoelace(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_berlin_tile_reads_every_building_on_its_own_ground(berlin):
    fps = read_citygml(berlin, FRAME, geoid_undulation_m=N_BERLIN_M)
    assert len(fps) == 40
    h = np.array([f.height_m for f in fps])
    assert 2.0 < h.min() and 45.0 < h.max() < 52.0  # PROVENANCE: about 3 to 51 m
    bases = np.array([f.props["base_height_m"] - N_BERLIN_M for f in fps])
    assert 30.0 < bases.min() and bases.max() < 40.0  # the ground there is about 34 m, not one flat plane
    assert bases.max() - bases.min() > 1.0


def test_a_known_building_against_the_file(berlin):
    """BLDG_0003000e00284e98: its ground surface as the file writes it (UTM 33N), reprojected
    here with pyproj on its own, against the footprint read from the file."""
    from pyproj import Transformer

    text = berlin.read_text()
    start = text.index('gml:id="BLDG_0003000e00284e98"')
    end = text.index("</bldg:Building>", start)
    block = text[start:end]
    ground = re.search(r"<bldg:GroundSurface.*?<gml:posList[^>]*>(.*?)</gml:posList>", block, re.S).group(1)
    g = np.array(ground.split(), float).reshape(-1, 3)
    all_z = np.concatenate([np.array(m.split(), float).reshape(-1, 3)[:, 2]
                            for m in re.findall(r"<gml:posList[^>]*>(.*?)</gml:posList>", block, re.S)])
    fp = next(f for f in read_citygml(berlin, FRAME, geoid_undulation_m=N_BERLIN_M)
              if f.ident == "BLDG_0003000e00284e98")
    assert fp.props["base_height_m"] == pytest.approx(g[:, 2].min() + N_BERLIN_M, abs=1e-6)
    assert fp.props["top_height_m"] == pytest.approx(all_z.max() + N_BERLIN_M, abs=1e-6)
    assert fp.height_m == pytest.approx(all_z.max() - g[:, 2].min(), abs=1e-3)
    # the outline: the ground polygon's area (UTM scale 0.99975 here) and its vertices
    assert fp.area_m2 == pytest.approx(_shoelace(g[:-1, :2]) / 0.99975 ** 2, rel=2e-3)
    lon, lat = Transformer.from_crs(25833, 4326, always_xy=True).transform(g[:, 0], g[:, 1])
    enu = FRAME.to_enu(geodetic_to_ecef(np.deg2rad(lat), np.deg2rad(lon), np.full(len(g), fp.props["top_height_m"])))
    d = np.min(np.linalg.norm(enu[:, None, :2] - fp.xy_m[None], axis=2), axis=1)
    assert np.max(d) < 0.05


@pytest.mark.parametrize("srs, code", [("EPSG:25833", 25833), ("urn:ogc:def:crs:EPSG::25832", 25832),
                                       ("urn:adv:crs:ETRS89_UTM33*DE_DHHN2016_NH", 25833),
                                       ("http://www.opengis.net/def/crs/EPSG/0/7415", 7415), ("local", None)])
def test_srs_names(srs, code):
    assert epsg_of(srs) == code


_CITY = ('<?xml version="1.0"?><core:CityModel xmlns:core="http://www.opengis.net/citygml/2.0" '
         'xmlns:bldg="http://www.opengis.net/citygml/building/2.0" xmlns:gml="http://www.opengis.net/gml">'
         '{body}</core:CityModel>')
_SOLID = ('<core:cityObjectMember><bldg:Building gml:id="b1"><bldg:lod1Solid><gml:Solid><gml:exterior>'
          '<gml:CompositeSurface><gml:surfaceMember><gml:Polygon><gml:exterior><gml:LinearRing>'
          '<gml:posList srsDimension="3">389000 5819000 34 389010 5819000 34 389010 5819010 34 389000 5819010 34 '
          '389000 5819000 34</gml:posList></gml:LinearRing></gml:exterior></gml:Polygon></gml:surfaceMember>'
          '<gml:surfaceMember><gml:Polygon><gml:exterior><gml:LinearRing><gml:posList srsDimension="3">'
          '389000 5819000 {top} 389010 5819000 {top} 389010 5819010 {top} 389000 5819010 {top} 389000 5819000 {top}'
          '</gml:posList></gml:LinearRing></gml:exterior></gml:Polygon></gml:surfaceMember></gml:CompositeSurface>'
          '</gml:exterior></gml:Solid></bldg:lod1Solid></bldg:Building></core:cityObjectMember>')


def test_lod1_solid_citygml2(tmp_path):
    f = tmp_path / "lod1.gml"
    f.write_text(_CITY.format(body=_SOLID.format(top=46)).replace('<core:cityObjectMember>',
                 '<gml:boundedBy><gml:Envelope srsName="EPSG:25833"/></gml:boundedBy><core:cityObjectMember>', 1))
    (fp,) = read_citygml(f, FRAME)
    assert fp.height_m == pytest.approx(12.0) and fp.area_m2 == pytest.approx(100.0 / 0.99975 ** 2, rel=2e-3)


@pytest.mark.parametrize("content, match", [
    (_CITY.format(body=_SOLID.format(top=46)), "no srsName"),
    (_CITY.format(body='<gml:boundedBy><gml:Envelope srsName="EPSG:25833"/></gml:boundedBy>'), "no buildings"),
    (_CITY.format(body='<gml:boundedBy><gml:Envelope srsName="EPSG:99999"/></gml:boundedBy>'),
     "a CRS pyproj does not know"),
    (_CITY.format(body=_SOLID.format(top=34)).replace('<core:cityObjectMember>',
     '<gml:boundedBy><gml:Envelope srsName="EPSG:25833"/></gml:boundedBy><core:cityObjectMember>', 1),
     "'b1': no height"),
    ("<core:CityModel", "not valid XML"),
    ("<kml/>", "not a CityGML file"),
])
def test_bad_citygml_is_named(tmp_path, content, match):
    f = tmp_path / "bad.gml"
    f.write_text(content)
    with pytest.raises(InputFileError, match=match) as e:
        read_citygml(f, FRAME)
    assert e.value.path == f


def test_the_data_set_reader_dispatches_citygml(berlin):
    from pgnss_graph.pipeline.dataset import read_city_model

    fps = read_city_model(berlin, FRAME, 10.0, geoid_undulation_m=N_BERLIN_M)
    assert len(fps) == 40 and {f.kind for f in fps} == {"building"}
