"""Buildings from CityGML 1.0 / 2.0 (LoD1, LoD2) as footprints standing on their own ground.

The XML is read with the standard library's parser and the coordinates reprojected with pyproj
from the ``srsName`` the file gives (EPSG codes, OGC URNs, the German AdV URNs such as
``urn:adv:crs:ETRS89_UTM33*DE_DHHN2016_NH``). A CityGML library would add little here: the
Python ones (``cjio`` works on CityJSON; citygml4j is Java) either convert the whole model or
do not exist for 1.0, and a ray caster needs only each building's outline and heights.

Each ``bldg:Building`` and each ``bldg:BuildingPart`` with geometry of its own becomes one or
more footprints: the outline is the union of all its polygons projected to the ground (ground,
wall and roof surfaces of LoD2, the faces of an LoD1/LoD2 solid or multi-surface; walls project
to nothing), the base the lowest z of its ground surfaces (else of all its polygons), the top
the highest z: a prism over the real outline, from the building's own ground to its ridge. An
outline that falls apart into several polygons gives one footprint per polygon.

Heights are those of the file's vertical datum. Official tiles use normal or orthometric heights
(Berlin: DHHN2016, about 39.5 m below the WGS-84 ellipsoid); ``geoid_undulation_m`` (N, ellipsoid
minus geoid) puts them on the GNSS's ellipsoidal heights.

Bad input (each an :class:`~pgnss_graph.errors.InputFileError` naming the file and building):
not XML or not CityGML, no ``srsName`` anywhere (coordinates in an unknown CRS), a CRS pyproj
does not know, no building with geometry, coordinates that are not numbers.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from ..errors import InputFileError
from ..frames import EnuFrame, geodetic_to_ecef
from .footprints import Footprint

log = logging.getLogger(__name__)

_SURFACES = {"GroundSurface", "RoofSurface", "WallSurface", "ClosureSurface", "OuterCeilingSurface",
             "OuterFloorSurface"}


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def epsg_of(srs: str) -> int | None:
    """The EPSG code (horizontal part) of a CityGML ``srsName``, or None when it names none."""
    s = srs.strip()
    m = (re.search(r"EPSG:+(?:[\d.]*:)?(\d{4,5})", s, re.IGNORECASE)
         or re.search(r"epsg/0/(\d{4,5})", s, re.IGNORECASE))
    if m:
        return int(m.group(1))
    m = re.search(r"ETRS89_UTM(\d{2})", s, re.IGNORECASE)  # urn:adv:crs:ETRS89_UTM33*DE_DHHN2016_NH
    if m:
        return 25800 + int(m.group(1))
    return None


def _polygons(el: ET.Element, path: Path, ident: str, dim: int) -> list[np.ndarray]:
    """(n, 3) exterior rings of every gml:Polygon under ``el``."""
    out = []
    for poly in (e for e in el.iter() if _local(e.tag) == "Polygon"):
        ext = next((e for e in poly if _local(e.tag) in ("exterior", "outerBoundaryIs")), None)
        if ext is None:
            continue
        vals = []
        for e in ext.iter():
            if _local(e.tag) in ("posList", "pos", "coordinates") and e.text:
                d = int(e.get("srsDimension", dim))
                try:
                    v = np.array(e.text.replace(",", " ").split(), float)
                except ValueError:
                    raise InputFileError(path, f"building {ident!r}: a coordinate is not a number") from None
                if d != 3 or v.size % 3:
                    raise InputFileError(path, f"building {ident!r}: {d}-D coordinates (3-D are needed)")
                vals.append(v.reshape(-1, 3))
        if vals:
            ring = np.vstack(vals)
            if ring.shape[0] >= 3 and np.isfinite(ring).all():
                out.append(ring)
    return out


def _own_geometry(b: ET.Element):
    """The elements of building ``b`` holding its geometry, not those of its BuildingParts."""
    for c in b:
        name = _local(c.tag)
        if name in ("consistsOfBuildingPart",):
            continue
        yield c


def read_citygml(path: str | Path, frame: EnuFrame, geoid_undulation_m: float = 0.0) -> list[Footprint]:
    """Footprints of every building and building part of a CityGML file in ``frame``'s ENU."""
    import shapely
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    p = Path(path)
    try:
        root = ET.parse(p).getroot()
    except ET.ParseError as exc:
        raise InputFileError(p, f"not valid XML ({exc})") from None
    except OSError as exc:
        raise InputFileError(p, f"cannot read ({exc.strerror})") from None
    if _local(root.tag) != "CityModel":
        raise InputFileError(p, f"not a CityGML file (root element <{_local(root.tag)}>)")
    srs = next((e.get("srsName") for e in root.iter() if e.get("srsName")), None)
    if not srs:
        raise InputFileError(p, "no srsName in the file: the coordinates' CRS is unknown")
    code = epsg_of(srs)
    try:
        crs = CRS.from_epsg(code) if code is not None else CRS.from_user_input(srs)
    except CRSError:
        raise InputFileError(p, f"srsName {srs!r}: a CRS pyproj does not know") from None
    to_wgs84 = Transformer.from_crs(crs, 4326, always_xy=True)
    dim = int(next((e.get("srsDimension") for e in root.iter() if e.get("srsDimension")), 3))
    out: list[Footprint] = []
    buildings = [e for e in root.iter() if _local(e.tag) in ("Building", "BuildingPart")]
    for n, b in enumerate(buildings):
        ident = next((v for k, v in b.attrib.items() if _local(k) == "id"), f"building{n + 1}")
        ground, rings = [], []
        for c in _own_geometry(b):
            name = _local(c.tag)
            if name == "boundedBy":  # LoD2 thematic surfaces
                for surf in (e for e in c.iter() if _local(e.tag) in _SURFACES):
                    polys = _polygons(surf, p, ident, dim)
                    rings += polys
                    if _local(surf.tag) == "GroundSurface":
                        ground += polys
            elif name.startswith("lod"):  # lod1Solid, lod2MultiSurface, ...
                rings += _polygons(c, p, ident, dim)
        if not rings:
            continue  # a building whose geometry is all in its parts
        allz = np.concatenate([r[:, 2] for r in rings])
        base = float(np.min(np.concatenate([r[:, 2] for r in ground]))) if ground else float(allz.min())
        top = float(allz.max())
        if not top > base:
            raise InputFileError(p, f"building {ident!r}: no height (top {top:.2f} = base {base:.2f})")
        outline = shapely.union_all([shapely.Polygon(r[:, :2]).buffer(0) for r in rings
                                     if abs(shapely.Polygon(r[:, :2]).area) > 1e-6])
        parts = list(getattr(outline, "geoms", [outline]))
        for j, poly in enumerate(q for q in parts if q.area > 0.5):
            xy = np.asarray(poly.exterior.coords)[:-1]
            lon, lat = to_wgs84.transform(xy[:, 0], xy[:, 1])
            h = top + geoid_undulation_m
            enu = frame.to_enu(geodetic_to_ecef(np.deg2rad(lat), np.deg2rad(lon), np.full(len(xy), h)))
            top_m = float(np.mean(enu[:, 2]))
            fid = ident if len(parts) == 1 else f"{ident}/{j + 1}"
            out.append(Footprint(enu[:, :2], top_m - (top - base), top_m, ident=fid, kind=_local(b.tag).lower(),
                                 props={"source": p.name, "base_height_m": base + geoid_undulation_m,
                                        "top_height_m": h}))
    if not out:
        raise InputFileError(p, "no buildings with geometry (bldg:Building / bldg:BuildingPart)")
    log.info("%s: %d footprints from %d buildings and parts (%s)", p, len(out), len(buildings), srs)
    return out


__all__ = ["read_citygml", "epsg_of"]
