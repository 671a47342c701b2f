"""Building footprints with heights, and GeoJSON in and out.

A footprint is a simple polygon (local ENU metres, counter-clockwise) extruded from ``base_m`` to
``top_m``. GeoJSON files hold WGS-84 longitude/latitude polygons (RFC 7946) with a ``height_m``
property (``height``, ``building:height`` and ``building:levels`` x 3 m are accepted too);
a ``"crs": "local_enu"`` member marks files whose coordinates are already ENU metres.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..frames import EnuFrame, ecef_to_geodetic, geodetic_to_ecef

LEVEL_HEIGHT_M = 3.0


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
        if np.allclose(xy[0], xy[-1]):
            xy = xy[:-1]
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


def read_geojson(path: str | Path, frame: EnuFrame | None = None) -> list[Footprint]:
    """Read building footprints from GeoJSON.

    Parameters
    ----------
    path : FeatureCollection of Polygon / MultiPolygon features
    frame : ENU frame to express lon/lat coordinates in (required unless the file says
        ``"crs": "local_enu"``)

    Raises
    ------
    InputFileError
        not GeoJSON, a polygon that is not closed or has fewer than 3 vertices, no height.
    """
    p = Path(path)
    if not p.exists():
        raise InputFileError(p, "file not found")
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise InputFileError(p, f"not valid JSON ({exc.msg})", exc.lineno) from None
    feats = doc.get("features") if isinstance(doc, dict) else None
    if not isinstance(feats, list):
        raise InputFileError(p, "not a GeoJSON FeatureCollection (no 'features' list)")
    local = doc.get("crs") == "local_enu"
    if not local and frame is None:
        raise InputFileError(p, "lon/lat footprints need an ENU frame to be expressed in")
    out: list[Footprint] = []
    for k, f in enumerate(feats):
        ident = str(f.get("id", f"feature{k}"))
        geom = f.get("geometry") or {}
        props = f.get("properties") or {}
        height = _height(props)
        if height is None:
            raise InputFileError(p, f"feature {ident} has no height (height_m, height, "
                                    "building:height or building:levels)")
        base = float(props.get("base_m", 0.0))
        polys = ([geom.get("coordinates")] if geom.get("type") == "Polygon" else
                 geom.get("coordinates") if geom.get("type") == "MultiPolygon" else None)
        if not polys:
            raise InputFileError(p, f"feature {ident}: geometry {geom.get('type')!r} is not a Polygon")
        for j, rings in enumerate(polys):
            ring = np.asarray(rings[0], dtype=float)
            if ring.ndim != 2 or len(ring) < 4:
                raise InputFileError(p, f"feature {ident}: a polygon needs at least 3 distinct "
                                        "vertices plus the closing one")
            if not np.allclose(ring[0], ring[-1]):
                raise InputFileError(p, f"feature {ident}: polygon ring is not closed (first "
                                        "and last positions differ)")
            if local:
                xy = ring[:-1, :2]
            else:
                ecef = geodetic_to_ecef(np.deg2rad(ring[:-1, 1]), np.deg2rad(ring[:-1, 0]), 0.0)
                xy = frame.to_enu(ecef)[:, :2]
            try:
                out.append(Footprint(xy, base, base + height, ident if j == 0 else f"{ident}.{j}",
                                     str(props.get("kind", "building"))))
            except ValueError as exc:
                raise InputFileError(p, f"feature {ident}: {exc}") from None
    return out


def _height(props: dict) -> float | None:
    for key in ("height_m", "height", "building:height"):
        v = props.get(key)
        if v is not None:
            try:
                h = float(str(v).replace("m", "").strip())
            except ValueError:
                continue
            if h > 0:
                return h
    lv = props.get("building:levels")
    if lv is not None:
        try:
            return float(lv) * LEVEL_HEIGHT_M
        except ValueError:
            return None
    return None
