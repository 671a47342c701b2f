"""Height extension of detected walls (Wen et al. eq. 2): the LiDAR's vertical field of view cuts
tall buildings off, so each wall's top edge is raised to the building's real height.

Sources, in order: the city model (the footprint edge that matches the wall: parallel within
``max_angle_deg``, within ``max_offset_m``, overlapping), a list of heights by building id, the
observed top when the LiDAR saw the roof edge (top below the field-of-view limit), else a
default height.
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
        self._ids = np.array(ids)

    def extend(self, w: Wall, sensor_enu_m: np.ndarray, fov_top_deg: float) -> None:
        """Set ``w.height_m`` and ``w.height_source`` (ENU wall; the sensor that saw it, ENU)."""
        h = self._from_map(w)
        if h is not None:
            w.height_m, w.height_source = h, "city model"
            return
        r = abs(float(np.dot(np.asarray(sensor_enu_m)[:2] - w.p0, w.normal[:2])))
        el_top = np.degrees(np.arctan2(w.z1 - sensor_enu_m[2], max(r, 1e-3)))
        if el_top < fov_top_deg - 2.0:  # the beams went over the top: the roof edge was seen
            w.height_m, w.height_source = w.z1, "observed"
        else:
            w.height_m, w.height_source = self.default_height_m, "default"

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
