"""Height extension of detected walls (Wen et al. eq. 2): the LiDAR's vertical field of view cuts
tall buildings off, so each wall's top edge is raised to the building's real height.

Sources, in order: the city model (the footprint edge that matches the wall: parallel within
``max_angle_deg``, within ``max_offset_m``, overlapping), a list of heights by building id, the
observed top when the LiDAR saw the roof edge; where the city model covers the place but no
footprint edge explains the wall, its observed top too (``unmapped``: a tree crown, a vehicle, a
building the map lacks; a lower bound); else a default height. Whether the roof edge was
seen is measured per wall in the sensor frame: its highest return lies below the frame's top
beam (``perception.frontend.detect_walls``; the sensor's real field of view, read off its
returns). Walls without that measurement are judged against ``fov_top_deg``, the configured
limit; a fixed 10 deg there took a VLP-16's (+15 deg) seen roofs of 3-10 m objects for cut-off
buildings, raised them to the 40 m default and flagged line-of-sight satellites as high as 70 deg
NLOS (old town).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..citymodel.footprints import Footprint
from .surfaces import Wall


@dataclass
class HeightSource:
    footprints: list[Footprint] = field(default_factory=list)  # ENU
    heights_by_id: dict[str, float] = field(default_factory=dict)
    default_height_m: float = 40.0
    max_angle_deg: float = 20.0
    max_offset_m: float = 6.0
    #: a wall no footprint edge explains, its top not seen, where the map covers the place (an
    #: edge midpoint within coverage_radius_m): True, its observed top (config.PerceptionSettings
    #: .unmapped_wall_height); False, the default height
    unmapped_observed: bool = True
    coverage_radius_m: float = 50.0

    def __post_init__(self) -> None:
        e0, e1, h, ids = [], [], [], []
        for fp in self.footprints:
            xy = fp.xy_m
            e0.append(xy)
            e1.append(np.roll(xy, -1, axis=0))
            hh = self.heights_by_id.get(fp.ident, fp.top_m)
            h.append(np.full(len(xy), hh))
            ids += [fp.ident] * len(xy)
        self._a = np.vstack(e0) if e0 else np.zeros((0, 2))
        self._b = np.vstack(e1) if e1 else np.zeros((0, 2))
        self._h = np.concatenate(h) if h else np.zeros(0)
        self._mid = 0.5 * (self._a + self._b)  # edge midpoints, for the coverage test
        self._ids = np.array(ids)

    def extend(self, w: Wall, sensor_enu_m: np.ndarray, fov_top_deg: float) -> None:
        """Set ``w.height_m`` and ``w.height_source`` (ENU wall; the sensor that saw it, ENU)."""
        h = self._from_map(w)
        if h is not None:
            w.height_m, w.height_source = h, "city model"
            return
        if w.roof_seen is not None:  # measured in the sensor frame against the frame's top beam
            seen = w.roof_seen
        else:  # a wall given without that measurement: against the stated field of view
            r = abs(float(np.dot(np.asarray(sensor_enu_m)[:2] - w.p0, w.normal[:2])))
            seen = np.degrees(np.arctan2(w.z1 - sensor_enu_m[2], max(r, 1e-3))) < fov_top_deg - 2.0
        if seen:  # the beams went over the top: the roof edge was seen
            w.height_m, w.height_source = w.z1, "observed"
        elif self.unmapped_observed and self._covered(w):
            w.height_m, w.height_source = w.z1, "unmapped"
        else:
            w.height_m, w.height_source = self.default_height_m, "default"

    def _covered(self, w: Wall) -> bool:
        if self._a.size == 0:
            return False
        mid = 0.5 * (w.p0 + w.p1)
        return bool(np.min(np.linalg.norm(self._mid - mid, axis=1)) < self.coverage_radius_m)

    def _from_map(self, w: Wall) -> float | None:
        if self._a.size == 0:
            return None
        d = self._b - self._a
        length = np.linalg.norm(d, axis=1)
        ok = length > 1e-6
        u = np.zeros_like(d)
        u[ok] = d[ok] / length[ok, None]
        wd = (w.p1 - w.p0) / max(w.length_m, 1e-9)
        parallel = np.abs(u @ wd) > np.cos(np.deg2rad(self.max_angle_deg))
        mid = 0.5 * (w.p0 + w.p1)
        rel = mid[None, :] - self._a
        off = np.abs(rel[:, 0] * u[:, 1] - rel[:, 1] * u[:, 0])
        s = np.einsum("ij,ij->i", rel, u)
        overlap = (s > -w.length_m / 2) & (s < length + w.length_m / 2)
        cand = ok & parallel & (off < self.max_offset_m) & overlap
        if not np.any(cand):
            return None
        i = np.nonzero(cand)[0][np.argmin(off[cand])]
        return float(self._h[i])
