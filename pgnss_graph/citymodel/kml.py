"""Extruded buildings from KML / KMZ (Google Earth, the UrbanNav TST model) as footprints.

Written here with the standard library's XML parser: the Python KML libraries (fastkml,
simplekml) are not installed here and are aimed at writing or at the full KML object model;
a city model needs only closed rings with a height, which is a few dozen lines.

What is read: every ``Placemark`` with a ``Polygon`` (its outer ring; inner rings, courtyards,
are ignored with a warning), a ``LinearRing`` or a closed ``LineString``, also inside
``MultiGeometry``, in KML 2.2 or the older Google namespaces. Coordinates are
``lon,lat[,alt]``. Heights, by ``altitudeMode``:

- ``absolute``: ``alt`` is the roof height. The KML specification means above sea level; the
  TST model's authors read it as WGS-84 ellipsoidal height (their MATLAB reader does), and the
  two differ by the geoid undulation (-2.1 m in Hong Kong). ``absolute_reference`` chooses:
  ``ellipsoid`` (default, as the authors) or ``geoid`` (then ``geoid_undulation_m`` is added);
- ``relativeToGround`` / ``relativeToSeaFloor``: ``alt`` is the height above the ground;
- ``clampToGround`` (the KML default): no height; ``default_height_m`` or an error.

The base of each building is the ground it stands on: ``ground_height_m`` (ellipsoidal) when
given; else, for ``absolute`` roofs, a level below the road -- walls extruded downwards, as
Google Earth extrudes them to the terrain: 10 m below the lower of the ENU origin and the lowest
roof of the file. Relative heights need a ground: ``ground_height_m``, else the ENU origin's.

Bad input (each an :class:`~pgnss_graph.errors.InputFileError` naming the file and placemark):
not XML or not KML, no building in the file, a ring that does not close (ends more than
``CLOSE_M`` apart; closer ends are taken as the same vertex), fewer than three
distinct vertices, coordinates that are not numbers or not on Earth, a roof that is not above
its base (zero or negative height).
"""

from __future__ import annotations

import logging
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np

from ..errors import InputFileError
from ..frames import EnuFrame, ecef_to_geodetic, geodetic_to_ecef
from .footprints import Footprint, ring_crossing

log = logging.getLogger(__name__)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _child(el: ET.Element, name: str) -> ET.Element | None:
    return next((c for c in el if _local(c.tag) == name), None)


def _text(el: ET.Element, name: str, default: str = "") -> str:
    c = _child(el, name)
    return (c.text or "").strip() if c is not None and c.text else default


def _read_root(path: Path) -> ET.Element:
    try:
        if path.suffix.lower() == ".kmz":
            with zipfile.ZipFile(path) as z:
                names = [n for n in z.namelist() if n.lower().endswith(".kml")]
                if not names:
                    raise InputFileError(path, "KMZ archive holds no .kml file")
                name = "doc.kml" if "doc.kml" in names else names[0]
                data = z.read(name)
        else:
            data = path.read_bytes()
        root = ET.fromstring(data)
    except zipfile.BadZipFile:
        raise InputFileError(path, "not a KMZ (zip) archive") from None
    except ET.ParseError as exc:
        raise InputFileError(path, f"not valid XML ({exc})") from None
    if _local(root.tag) != "kml":
        raise InputFileError(path, f"not a KML file (root element <{_local(root.tag)}>)")
    return root


def _rings(geom: ET.Element):
    """(ring element kind, coordinates text, altitudeMode, has inner rings) of a geometry."""
    kind = _local(geom.tag)
    if kind == "MultiGeometry":
        for g in geom:
            yield from _rings(g)
        return
    mode = _text(geom, "altitudeMode") or _text(geom, "{http://www.google.com/kml/ext/2.2}altitudeMode")
    if kind == "Polygon":
        outer = _child(geom, "outerBoundaryIs")
        ring = _child(outer, "LinearRing") if outer is not None else None
        inner = _child(geom, "innerBoundaryIs") is not None
        if ring is not None:
            yield "Polygon", _text(ring, "coordinates"), mode or "clampToGround", inner
    elif kind in ("LinearRing", "LineString"):
        yield kind, _text(geom, "coordinates"), mode or "clampToGround", False


#: a ring whose ends are this close is closed (the TST model's b7a misses by 3 cm)
CLOSE_M = 0.5


def _gap_m(a: np.ndarray, b: np.ndarray) -> float:
    """Distance (m) between two lon/lat points a few metres apart (equirectangular)."""
    k = np.pi / 180.0 * 6_371_000.0
    return float(np.hypot((a[0] - b[0]) * k * np.cos(np.deg2rad(a[1])), (a[1] - b[1]) * k))


def _coords(path: Path, name: str, text: str) -> np.ndarray:
    rows = []
    for tok in text.split():
        parts = tok.split(",")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise InputFileError(path, f"placemark {name!r}: coordinate {tok!r} is not lon,lat[,alt]") from None
        if len(vals) not in (2, 3) or not np.isfinite(vals).all():
            raise InputFileError(path, f"placemark {name!r}: coordinate {tok!r} is not lon,lat[,alt]")
        rows.append(vals + [np.nan] * (3 - len(vals)))
    c = np.array(rows, float).reshape(-1, 3)
    if c.size and (np.abs(c[:, 1]).max() > 90 or np.abs(c[:, 0]).max() > 180):
        raise InputFileError(path, f"placemark {name!r}: a longitude/latitude outside ±180/±90 degrees")
    return c


def read_kml(path: str | Path, frame: EnuFrame, ground_height_m: float | None = None,
             default_height_m: float | None = None, absolute_reference: str = "ellipsoid",
             geoid_undulation_m: float = 0.0) -> list[Footprint]:
    """Buildings of a KML/KMZ file as footprints in ``frame``'s ENU (see the module docstring).

    Parameters
    ----------
    ground_height_m : WGS-84 ellipsoidal height of the ground the buildings stand on
    default_height_m : height of ``clampToGround`` rings (None: they are an error)
    absolute_reference : 'ellipsoid' or 'geoid': what ``absolute`` altitudes are heights above
    geoid_undulation_m : N (ellipsoid minus geoid) added to ``geoid`` heights
    """
    p = Path(path)
    if absolute_reference not in ("ellipsoid", "geoid"):
        raise ValueError(f"absolute_reference must be 'ellipsoid' or 'geoid', not {absolute_reference!r}")
    root = _read_root(p)
    h0 = float(ecef_to_geodetic(frame.origin_ecef_m)[2])
    found = []  # (name, lon/lat (n, 2), roof ellipsoidal or None, relative height or None)
    n_inner = 0
    for k, pm in enumerate(el for el in root.iter() if _local(el.tag) == "Placemark"):
        name = _text(pm, "name") or f"placemark{k + 1}"
        for geom in pm:
            for kind, text, mode, inner in _rings(geom):
                c = _coords(p, name, text)
                if c.shape[0] < 3:
                    raise InputFileError(p, f"placemark {name!r}: a {kind} with {c.shape[0]} vertices is no building")
                gap_m = _gap_m(c[0, :2], c[-1, :2])
                if gap_m > CLOSE_M:
                    raise InputFileError(p, f"placemark {name!r}: the {kind} does not close (first vertex "
                                            f"{c[0, 0]:.7f},{c[0, 1]:.7f}, last {c[-1, 0]:.7f},{c[-1, 1]:.7f}: "
                                            f"{gap_m:.1f} m apart)")
                n_inner += inner
                alt = c[:, 2]
                if mode == "absolute":
                    if not np.isfinite(alt).all():
                        raise InputFileError(p, f"placemark {name!r}: absolute altitude without z values")
                    roof = float(alt.max()) + (geoid_undulation_m if absolute_reference == "geoid" else 0.0)
                    found.append((name, c[:-1, :2], roof, None))
                elif mode in ("relativeToGround", "relativeToSeaFloor"):
                    if not np.isfinite(alt).all():
                        raise InputFileError(p, f"placemark {name!r}: {mode} altitude without z values")
                    found.append((name, c[:-1, :2], None, float(alt.max())))
                elif mode == "clampToGround":
                    if default_height_m is None:
                        raise InputFileError(p, f"placemark {name!r}: clampToGround ring has no height "
                                                "(give a default height)")
                    found.append((name, c[:-1, :2], None, float(default_height_m)))
                else:
                    raise InputFileError(p, f"placemark {name!r}: unknown altitudeMode {mode!r}")
    if not found:
        raise InputFileError(p, "no buildings: no Placemark with a Polygon, LinearRing or closed LineString")
    if n_inner:
        log.warning("%s: inner rings (courtyards) of %d polygons ignored: the buildings are filled", p, n_inner)
    roofs = [r for _, _, r, _ in found if r is not None]
    if ground_height_m is not None:
        ground = float(ground_height_m)
        base_abs = ground
    else:
        ground = h0
        base_abs = min([h0] + roofs) - 10.0  # walls extruded below the road
    out = []
    for name, lonlat, roof, rel in found:
        top_h = roof if roof is not None else ground + rel
        base_h = base_abs if roof is not None else ground
        if not top_h > base_h:
            raise InputFileError(p, f"placemark {name!r}: roof at {top_h:.1f} m is not above its base at "
                                    f"{base_h:.1f} m (zero or negative height)")
        lat, lon = np.deg2rad(lonlat[:, 1]), np.deg2rad(lonlat[:, 0])
        enu = frame.to_enu(geodetic_to_ecef(lat, lon, np.full(lat.size, top_h)))
        xy = enu[:, :2]
        why = ring_crossing(xy)
        if why:
            raise InputFileError(p, f"placemark {name!r}: outline {why}")
        # the ENU frame's up axis is the origin's: heights at the building are its ENU z
        top_m = float(np.mean(enu[:, 2]))
        base_m = top_m - (top_h - base_h)
        try:
            out.append(Footprint(xy, base_m, top_m, ident=name, props={"source": p.name}))
        except ValueError as exc:
            raise InputFileError(p, f"placemark {name!r}: {exc}") from None
    return out


__all__ = ["read_kml"]
