"""Building footprints from OpenStreetMap extracts (``.osm.pbf``, ``.osm``) through pyosmium.

pyosmium (libosmium) assembles closed ``building`` ways and multipolygon relations into areas;
each outer ring becomes a :class:`Footprint` (inner courtyards are not holes in an extruded
prism, so they are dropped, which a LiDAR at street level cannot tell apart). Heights, in the
order OSM mappers use them: ``height`` / ``building:height`` (metres by default; ``m``,
``ft``, ``'`` and feet-and-inches ``12'6"`` are understood, see
:func:`~pgnss_graph.citymodel.footprints.parse_length_m`), else ``building:levels``
(+ ``roof:levels``) x 3 m, else ``default_height_m``; bases from ``min_height`` or
``building:min_level`` x 3 m. A value that is not a length (``height=tall``) is passed over
for the next source. How many heights came from each source is returned, since most OSM
buildings carry no height at all.

Buildings that cannot be assembled, or whose outline crosses itself, are listed in
``OsmBuildings.skipped`` with the reason:
most often, in an extract cut out of a bigger file, ways crossing the cut whose nodes outside
it are missing (libosmium cannot close their ring).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..frames import EnuFrame, ecef_to_geodetic, geodetic_to_ecef
from .footprints import LEVEL_HEIGHT_M, Footprint, parse_length_m, ring_crossing


@dataclass
class OsmBuildings:
    footprints: list[Footprint]
    height_sources: dict[str, int] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)


def _metres(v: str | None) -> float | None:
    return parse_length_m(v)


def building_height_m(tags: dict[str, str], default_height_m: float) -> tuple[float, float, str]:
    """(base, top, source) of a building from its OSM tags, metres above ground.

    ``source`` is the tag the top came from (``height``, ``building:height``,
    ``building:levels``) or ``default``. A height at or below the base is passed over.
    """
    base = _metres(tags.get("min_height"))
    if base is None:
        lv = _metres(tags.get("building:min_level"))
        base = lv * LEVEL_HEIGHT_M if lv is not None else 0.0
    for key in ("height", "building:height"):
        h = _metres(tags.get(key))
        if h is not None and h > base:
            return base, h, key
    lv = _metres(tags.get("building:levels"))
    if lv is not None and lv > 0:
        roof = _metres(tags.get("roof:levels")) or 0.0
        return base, base + (lv + roof) * LEVEL_HEIGHT_M, "building:levels"
    return base, base + default_height_m, "default"


def read_osm_buildings(path: str | Path, frame: EnuFrame, default_height_m: float = 10.0,
                       ground_height_m: float | None = None) -> OsmBuildings:
    """Footprints (ENU metres of ``frame``) of every building in an OSM file.

    ``ground_height_m``: ellipsoidal height of the ground, so that footprints sit on it in ENU
    (default: the frame origin's height, i.e. base 0 in ENU).
    """
    import osmium

    p = Path(path)
    if not p.exists():
        raise InputFileError(p, "OSM file not found")
    z0 = 0.0 if ground_height_m is None else ground_height_m - float(ecef_to_geodetic(frame.origin_ecef_m)[2])
    out = OsmBuildings([])
    candidates: dict[tuple[str, int], str] = {}  # building ways/multipolygons -> why no area
    assembled: set[tuple[str, int]] = set()
    try:
        proc = osmium.FileProcessor(str(p)).with_areas().with_filter(osmium.filter.KeyFilter("building"))
        for obj in proc:
            if obj.is_way():
                missing = sum(not n.location.valid() for n in obj.nodes)
                candidates[("way", obj.id)] = (
                    "way not closed" if not obj.is_closed() else
                    f"{missing} of {len(obj.nodes)} nodes missing from the extract" if missing else
                    "ring could not be assembled (invalid geometry)")
                continue
            if obj.is_relation():
                if obj.tags.get("type") in ("multipolygon", "building"):
                    candidates[("relation", obj.id)] = ("multipolygon not assembled (members "
                                                        "missing from the extract, or open rings)")
                continue
            if not obj.is_area():
                continue
            assembled.add(("way" if obj.from_way() else "relation", obj.orig_id()))
            tags = {t.k: t.v for t in obj.tags}
            base, top, src = building_height_m(tags, default_height_m)
            rings = list(obj.outer_rings())
            if not rings:  # libosmium keeps an area it could not build, with no ring
                out.skipped.append(f"area {obj.id} (osm{obj.orig_id()}): no valid outer ring "
                                   "(the outline crosses itself, or is broken)")
            for j, ring in enumerate(rings):
                ll = np.array([(n.lat, n.lon) for n in ring], float)
                if len(ll) < 4:
                    out.skipped.append(f"area {obj.id}: ring with {len(ll)} nodes")
                    continue
                ecef = geodetic_to_ecef(np.deg2rad(ll[:, 0]), np.deg2rad(ll[:, 1]), np.zeros(len(ll)))
                xy = frame.to_enu(ecef)[:, :2]
                crossing = ring_crossing(ll[:, ::-1])  # lon, lat
                if crossing:
                    out.skipped.append(f"area {obj.id}: {crossing}")
                    continue
                try:
                    fp = Footprint(xy, z0 + base, z0 + top, ident=f"osm{obj.orig_id()}"
                                   + (f"_{j}" if j else ""), kind=tags.get("building", "building"))
                except ValueError as exc:
                    out.skipped.append(f"area {obj.id}: {exc}")
                    continue
                out.footprints.append(fp)
                out.height_sources[src] = out.height_sources.get(src, 0) + 1
    except RuntimeError as exc:  # libosmium's parse errors
        raise InputFileError(p, f"cannot read as OpenStreetMap data ({exc})") from None
    for (kind, ident), why in candidates.items():
        if (kind, ident) not in assembled:
            out.skipped.append(f"{kind} {ident}: {why}")
    if not out.footprints:
        raise InputFileError(p, "no building footprints in this OSM file")
    return out


__all__ = ["read_osm_buildings", "building_height_m", "OsmBuildings"]
