"""Building footprints with heights, and GeoJSON in and out.

A footprint is a simple polygon (local ENU metres, counter-clockwise) extruded from ``base_m`` to
``top_m``. GeoJSON files hold WGS-84 longitude/latitude polygons (RFC 7946) with a ``height_m``
property (``height``, ``building:height`` and ``building:levels`` x 3 m are accepted too, the
first one present is used; string values may carry a unit, see :func:`parse_length_m`);
a ``"crs": "local_enu"`` member marks files whose coordinates are already ENU metres.

What :func:`read_geojson` does with bad input (each an :class:`~pgnss_graph.errors.InputFileError`
naming the file and, where there is one, the feature):

- an empty file, invalid JSON, or JSON that is not a FeatureCollection: error;
- a FeatureCollection with no features: no footprints (an open-sky map), not an error;
- a feature whose geometry is missing or not a Polygon / MultiPolygon (Point, LineString, ...):
  error -- a building map must not lose buildings silently;
- a ring that is not closed (first and last positions differ): error. RFC 7946 requires closed
  rings, and an open ring usually means a truncated or hand-edited file, so it is not closed
  silently;
- a ring with fewer than 3 distinct vertices, or coordinates that are not numbers: error;
- a ring that crosses or touches itself (a bow-tie): error naming the feature and the place;
- no height: error, unless ``default_height_m`` is given, in which case the default is used and
  one warning lists the features concerned; a height that is present but not a positive length
  (``"height_m": "tall"``, ``-3``): error.
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..frames import EnuFrame, ecef_to_geodetic, geodetic_to_ecef

log = logging.getLogger(__name__)

LEVEL_HEIGHT_M = 3.0
FOOT_M = 0.3048
INCH_M = 0.0254

_LENGTH = re.compile(r"^\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*(m|meters?|metres?|ft|feet|foot|')?\s*$",
                     re.IGNORECASE)
_FEET_INCHES = re.compile(r"""^\s*([0-9]+)\s*'\s*([0-9]+(?:\.[0-9]*)?)\s*(?:"|'')\s*$""")


def parse_length_m(value) -> float | None:
    """A length in metres from an OSM-style value, or None when it is not one.

    Numbers are metres; strings may carry a unit: ``"12"``, ``"12.5 m"``, ``"12,5"`` (decimal
    comma), ``"40 ft"`` / ``"40'"`` (feet), ``"12'6\""`` (feet and inches), as the OSM ``height``
    key documents. Negative values, ranges (``"10-12"``), other units and words give None.
    """
    if value is None or isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        v = float(value)
        return v if np.isfinite(v) and v >= 0 else None
    text = str(value).replace(",", ".")
    m = _FEET_INCHES.match(text)
    if m:
        return float(m.group(1)) * FOOT_M + float(m.group(2)) * INCH_M
    m = _LENGTH.match(text)
    if not m:
        return None
    unit = (m.group(2) or "m").lower()
    return float(m.group(1)) * (FOOT_M if unit in ("ft", "feet", "foot", "'") else 1.0)


@dataclass
class Footprint:
    """An extruded polygon.

    Attributes
    ----------
    xy_m : (n, 2) vertices in ENU metres, counter-clockwise, not repeating the first
    base_m, top_m : bottom and top heights above the ENU origin, metres
    ident : identifier (GeoJSON ``id`` or a generated one)
    kind : 'building', 'podium', 'tower', ... (free text, kept in GeoJSON properties)
    """

    xy_m: np.ndarray
    base_m: float
    top_m: float
    ident: str = ""
    kind: str = "building"
    props: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy_m, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] < 3:
            raise ValueError(f"footprint {self.ident!r} needs at least 3 (x, y) vertices")
        if not np.isfinite(xy).all():
            raise ValueError(f"footprint {self.ident!r} has non-finite vertices")
        if np.allclose(xy[0], xy[-1]):
            xy = xy[:-1]
        if xy.shape[0] < 3 or abs(signed_area(xy)) < 1e-6:
            raise ValueError(f"footprint {self.ident!r} has no area (fewer than 3 vertices, or "
                             "all on one line)")
        if signed_area(xy) < 0:
            xy = xy[::-1]
        self.xy_m = xy
        if not self.top_m > self.base_m:
            raise ValueError(f"footprint {self.ident!r}: top {self.top_m} m is not above base "
                             f"{self.base_m} m")

    @property
    def height_m(self) -> float:
        return self.top_m - self.base_m

    @property
    def area_m2(self) -> float:
        return abs(signed_area(self.xy_m))


def ring_crossing(xy: np.ndarray) -> str | None:
    """Why a footprint's outline is not a simple ring (it crosses or touches itself: a bow-tie,
    a figure eight), with the place in ``xy``'s own coordinates, or None when it is simple.

    Such a ring has no inside a wall model can be extruded from (its signed area is the
    difference of its loops), so ray casting against it would be wrong.
    """
    import shapely

    xy = np.asarray(xy, float)[:, :2]
    if len(xy) >= 2 and not np.allclose(xy[0], xy[-1]):
        xy = np.vstack([xy, xy[:1]])
    if len(xy) < 5:  # a triangle cannot cross itself
        return None
    sv = np.linalg.svd(xy - xy.mean(axis=0), compute_uv=False)
    if sv[1] <= 1e-9 * max(sv[0], 1e-300):  # all on one line: no area, not a crossing
        return None
    ring = shapely.LinearRing(xy)
    if ring.is_simple:
        return None
    reason = shapely.is_valid_reason(shapely.Polygon(ring))
    m = re.search(r"\[([-0-9.eE+]+) ([-0-9.eE+]+)", reason)
    where = f" at ({float(m.group(1)):.7g}, {float(m.group(2)):.7g})" if m else ""
    return f"outline crosses itself{where}: not a simple polygon"


def signed_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def rectangle(cx: float, cy: float, length: float, width: float, yaw_rad: float = 0.0) -> np.ndarray:
    """(4, 2) counter-clockwise corners of a rectangle centred at (cx, cy)."""
    hx, hy = 0.5 * length, 0.5 * width
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def write_geojson(path: str | Path, footprints: list[Footprint], frame: EnuFrame,
                  origin_height_m: float) -> Path:
    """Write footprints as WGS-84 GeoJSON polygons with ``height_m`` (and ``base_m``) properties.

    Heights are relative to the ground at the ENU origin (``origin_height_m`` ellipsoidal).
    """
    feats = []
    for fp in footprints:
        enu = np.column_stack([fp.xy_m, np.zeros(len(fp.xy_m))])
        lat, lon, _ = ecef_to_geodetic(frame.to_ecef(enu))
        ring = np.column_stack([np.rad2deg(lon), np.rad2deg(lat)])
        ring = np.vstack([ring, ring[:1]])
        props = {"height_m": round(fp.height_m, 2), "base_m": round(fp.base_m, 2),
                 "kind": fp.kind, **fp.props}
        feats.append({"type": "Feature", "id": fp.ident, "properties": props,
                      "geometry": {"type": "Polygon",
                                   "coordinates": [[[round(float(a), 9), round(float(b), 9)]
                                                    for a, b in ring]]}})
    doc = {"type": "FeatureCollection",
           "pgnss_ground_height_m": origin_height_m, "features": feats}
    Path(path).write_text(json.dumps(doc, indent=1))
    return Path(path)


def read_geojson(path: str | Path, frame: EnuFrame | None = None,
                 default_height_m: float | None = None) -> list[Footprint]:
    """Read building footprints from GeoJSON.

    Parameters
    ----------
    path : FeatureCollection of Polygon / MultiPolygon features
    frame : ENU frame to express lon/lat coordinates in (required unless the file says
        ``"crs": "local_enu"``)
    default_height_m : height of features that have none (a warning lists them); None (the
        default): such a feature is an error

    Raises
    ------
    InputFileError
        see the module docstring: empty or not GeoJSON, a geometry that is not a polygon, a
        polygon that is not closed or has fewer than 3 vertices, no height.
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(p, "file not found")
    if p.is_dir():
        raise InputFileError(p, "is a directory, not a GeoJSON file")
    text = p.read_text()
    if not text.strip():
        raise InputFileError(p, "file is empty (expected a GeoJSON FeatureCollection)")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputFileError(p, f"not valid JSON ({exc.msg})", exc.lineno) from None
    feats = doc.get("features") if isinstance(doc, dict) else None
    if not isinstance(feats, list):
        raise InputFileError(p, "not a GeoJSON FeatureCollection (no 'features' list)")
    local = doc.get("crs") == "local_enu"
    if not local and frame is None:
        raise InputFileError(p, "lon/lat footprints need an ENU frame to be expressed in")
    if default_height_m is not None and not default_height_m > 0:
        raise ValueError(f"default_height_m must be positive, got {default_height_m}")
    out: list[Footprint] = []
    defaulted: list[str] = []
    for k, f in enumerate(feats):
        if not isinstance(f, dict):
            raise InputFileError(p, f"feature {k} is not a GeoJSON Feature object")
        ident = str(f.get("id", f"feature{k}"))
        geom = f.get("geometry")
        props = f.get("properties") or {}
        if not isinstance(geom, dict):
            raise InputFileError(p, f"feature {ident} has no geometry")
        gtype = geom.get("type")
        if gtype not in ("Polygon", "MultiPolygon"):
            raise InputFileError(p, f"feature {ident}: geometry {gtype!r} is not a Polygon or "
                                    "MultiPolygon (building footprints are areas)")
        coords = geom.get("coordinates")
        polys = [coords] if gtype == "Polygon" else coords
        if not isinstance(polys, list) or not polys or not all(isinstance(r, list) and r for r in polys):
            raise InputFileError(p, f"feature {ident}: {gtype} has no coordinates")
        try:
            height = _height(props)
        except ValueError as exc:
            raise InputFileError(p, f"feature {ident}: {exc}") from None
        if height is None:
            if default_height_m is None:
                raise InputFileError(p, f"feature {ident} has no height (height_m, height, "
                                        "building:height or building:levels)")
            height = float(default_height_m)
            defaulted.append(ident)
        try:
            base = float(props.get("base_m", 0.0))  # may be negative: below the ENU origin
        except (TypeError, ValueError):
            raise InputFileError(p, f"feature {ident}: base_m {props.get('base_m')!r} is not a "
                                    "number (metres)") from None
        for j, rings in enumerate(polys):
            try:
                ring = np.asarray(rings[0], dtype=float)
            except (TypeError, ValueError):
                raise InputFileError(p, f"feature {ident}: polygon coordinates are not "
                                        "[longitude, latitude] number pairs") from None
            if ring.ndim != 2 or ring.shape[1] < 2 or not np.isfinite(ring).all():
                raise InputFileError(p, f"feature {ident}: polygon coordinates are not "
                                        "[longitude, latitude] number pairs")
            if len(ring) >= 2 and not np.allclose(ring[0], ring[-1]):
                raise InputFileError(p, f"feature {ident}: polygon ring is not closed (first "
                                        "and last positions differ; GeoJSON rings repeat the "
                                        "first position at the end)")
            if len(ring) < 4:
                raise InputFileError(p, f"feature {ident}: a polygon needs at least 3 distinct "
                                        "vertices plus the closing one")
            if local:
                xy = ring[:-1, :2]
            else:
                ecef = geodetic_to_ecef(np.deg2rad(ring[:-1, 1]), np.deg2rad(ring[:-1, 0]), 0.0)
                xy = frame.to_enu(ecef)[:, :2]
            crossing = ring_crossing(ring[:, :2])  # in the file's own coordinates
            if crossing:
                raise InputFileError(p, f"feature {ident}: {crossing}")
            try:
                out.append(Footprint(xy, base, base + height, ident if j == 0 else f"{ident}.{j}",
                                     str(props.get("kind", "building"))))
            except ValueError as exc:
                raise InputFileError(p, f"feature {ident}: {exc}") from None
    if defaulted:
        log.warning("%s: %d feature(s) without a height get the default %.1f m: %s%s", p,
                    len(defaulted), default_height_m, ", ".join(defaulted[:10]),
                    " ..." if len(defaulted) > 10 else "")
    return out


def _height(props: dict) -> float | None:
    """Height (m) from the first height property present; None when there is none.

    Raises ValueError for a property that is present but not a positive length.
    """
    for key in ("height_m", "height", "building:height"):
        v = props.get(key)
        if v is None:
            continue
        h = parse_length_m(v)
        if h is None or h <= 0:
            raise ValueError(f"{key} {v!r} is not a positive length")
        return h
    lv = props.get("building:levels")
    if lv is not None:
        try:
            n = float(str(lv).replace(",", ".")) if not isinstance(lv, bool) else None
        except ValueError:
            n = None
        if n is None or not np.isfinite(n) or n <= 0:
            raise ValueError(f"building:levels {lv!r} is not a positive number of levels")
        return n * LEVEL_HEIGHT_M
    return None
