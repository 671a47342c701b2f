"""Building surfaces among the clusters of a LiDAR frame, and a map of them over time.

A building wall is a near-vertical plane (RANSAC inside a cluster: |n_z| < sin 15 deg) that is
long (>= ``min_length_m``), planar (enough inliers) and belongs to a cluster that is not the size
of a vehicle (a double-decker bus is 11 x 2.5 x 4.4 m; walls seen from the street are usually
longer, and their visible height is cut by the LiDAR's field of view, so height alone cannot
separate them). ``WallMap`` accumulates walls in the ENU frame across frames, merging repeated
sightings of the same plane, so a wall hidden behind a bus in one frame is still known; with
``min_hits`` > 1 a wall must be seen in that many frames before it counts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict

from ..citymodel.mesh import Walls
from .plane_fit import ransac_plane
from .segmentation import Cluster


class SurfaceConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    min_length_m: float = 4.0
    min_height_m: float = 2.5
    min_inliers: int = 25
    plane_distance_m: float = 0.3
    max_planes_per_cluster: int = 4
    vehicle_max_size_m: tuple[float, float, float] = (12.0, 3.0, 4.6)  # len, wid, hei
    merge_angle_deg: float = 12.0
    merge_distance_m: float = 1.5
    min_hits: int = 1
    long_wall_m: float = 20.0  # accepted from a single frame


@dataclass
class Wall:
    """A wall rectangle: base segment p0 -> p1 (x, y), heights z0..z1, unit normal (3,) pointing
    to the street side (towards the sensor that saw it)."""

    p0: np.ndarray
    p1: np.ndarray
    z0: float
    z1: float
    normal: np.ndarray
    n_points: int
    hits: int = 1
    last_seen_s: float = 0.0
    height_m: float | None = None  # extended height (height source), None until set
    height_source: str = ""
    #: elevation (rad, sensor frame) of the wall's highest point, and whether the LiDAR saw its
    #: roof edge (the wall ends below the frame's top beam; None: not measured, see
    #: ``perception.frontend.detect_walls``)
    top_el_rad: float | None = None
    roof_seen: bool | None = None

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0))


def is_vehicle(box: np.ndarray, cfg: SurfaceConfig) -> bool:
    ln, wd, ht = cfg.vehicle_max_size_m
    return box[6] <= ln and box[7] <= wd and box[8] <= ht


def walls_in_cluster(c: Cluster, cfg: SurfaceConfig) -> list[Wall]:
    """Vertical planes of one cluster (sensor frame; the sensor is at the origin)."""
    if c.height_m < cfg.min_height_m or is_vehicle(c.box, cfg) or len(c.points) < cfg.min_inliers:
        return []
    pts = c.points
    out = []
    for _ in range(cfg.max_planes_per_cluster):
        if len(pts) < cfg.min_inliers or _xy_extent_m(pts) < cfg.min_length_m:
            break  # too few points, or too short across for any wall (its length lies within the extent)
        plane, idx = ransac_plane(pts, cfg.plane_distance_m, 150)
        if len(idx) < cfg.min_inliers:
            break
        n = np.asarray(plane[:3], float)
        n /= np.linalg.norm(n)
        inl = pts[idx]
        rest = np.ones(len(pts), bool)
        rest[idx] = False
        pts = pts[rest]
        if abs(n[2]) > np.sin(np.deg2rad(15.0)):
            continue  # roof or canopy, not a wall
        nh = np.array([n[0], n[1], 0.0])
        nh /= np.linalg.norm(nh)
        centre = inl.mean(axis=0)
        if np.dot(nh, -centre) < 0:  # face the sensor
            nh = -nh
        along = np.array([-nh[1], nh[0]])
        s = (inl[:, :2] - centre[:2]) @ along
        s_lo, s_hi = percentiles_1_99(s)
        if s_hi - s_lo < cfg.min_length_m:
            continue
        p0, p1 = centre[:2] + s_lo * along, centre[:2] + s_hi * along  # on the plane
        z_lo, z_hi = percentiles_1_99(inl[:, 2])
        top_el = float(np.max(np.arctan2(inl[:, 2], np.hypot(inl[:, 0], inl[:, 1]))))
        out.append(Wall(p0, p1, z_lo, z_hi, nh, len(inl), top_el_rad=top_el))
    return out


def _xy_extent_m(pts: np.ndarray) -> float:
    """Diagonal of the points' axis-aligned horizontal bounding box: no segment through them is
    longer (a cheap test before a plane fit; the skipped fits would have found no wall, and each
    fit draws from its own seed, so the others' results do not change)."""
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    return float(np.hypot(*(hi - lo)))


def percentiles_1_99(a: np.ndarray) -> tuple[float, float]:
    """``np.percentile(a, 1)`` and ``np.percentile(a, 99)`` of a non-empty 1-D array, bit for bit
    (numpy's linear method and its interpolation formula), from one sort: the two numpy calls cost
    five times as much and were a fifth of the wall detection's time."""
    srt = np.sort(a)
    n = srt.size
    out = []
    for q in (0.01, 0.99):
        v = (n - 1) * q
        if v >= n - 1:
            out.append(float(srt[-1]))
            continue
        i = int(np.floor(v))
        g = v - i
        lo, hi = srt[i], srt[i + 1]
        diff = hi - lo
        out.append(float(hi - diff * (1 - g) if g >= 0.5 else lo + diff * g))
    return out[0], out[1]


def transform_walls(walls: list[Wall], R: np.ndarray, t: np.ndarray) -> list[Wall]:
    """Walls from the sensor frame into another (p' = R p + t), keeping them vertical."""
    out = []
    for w in walls:
        a = R @ np.array([*w.p0, w.z0]) + t
        b = R @ np.array([*w.p1, w.z0]) + t
        n = R @ w.normal
        n = np.array([n[0], n[1], 0.0])
        n /= np.linalg.norm(n)
        dz = (R @ np.array([*w.p0, w.z1]) + t)[2] - a[2]
        out.append(Wall(a[:2], b[:2], float(a[2]), float(a[2] + dz), n, w.n_points, w.hits,
                        w.last_seen_s, w.height_m, w.height_source, w.top_el_rad, w.roof_seen))
    return out


@dataclass
class WallMap:
    """Walls accumulated in ENU over time (buildings do not move; buses do)."""

    cfg: SurfaceConfig = field(default_factory=SurfaceConfig)
    walls: list[Wall] = field(default_factory=list)

    def add(self, new: list[Wall], t_s: float) -> None:
        for w in new:
            w.last_seen_s = t_s
            m = self._match(w)
            if m is None:
                self.walls.append(w)
                continue
            # Merge: union of the extents along the existing wall's direction.
            d = (m.p1 - m.p0) / max(m.length_m, 1e-9)
            s = [0.0, m.length_m, float(np.dot(w.p0 - m.p0, d)), float(np.dot(w.p1 - m.p0, d))]
            lo, hi = min(s), max(s)
            m.p0, m.p1 = m.p0 + lo * d, m.p0 + hi * d
            m.z0, m.z1 = min(m.z0, w.z0), max(m.z1, w.z1)
            if w.height_source == "observed" and m.height_source in ("default", "unmapped"):
                # a frame that saw the roof edge replaces the guess of frames that did not
                m.height_m, m.height_source, m.roof_seen = w.height_m, w.height_source, True
            elif w.height_source == m.height_source and m.height_source in ("observed", "unmapped"):
                m.height_m = max(m.height_m, w.height_m)
            m.n_points += w.n_points
            if m.last_seen_s != t_s:
                m.hits += 1
            m.last_seen_s = t_s

    def _match(self, w: Wall) -> Wall | None:
        best, best_d = None, np.inf
        for m in self.walls:
            if np.dot(m.normal, w.normal) < np.cos(np.deg2rad(self.cfg.merge_angle_deg)):
                continue
            dist = abs(np.dot(0.5 * (w.p0 + w.p1) - m.p0, m.normal[:2]))
            if dist > self.cfg.merge_distance_m:
                continue
            d = (m.p1 - m.p0) / max(m.length_m, 1e-9)
            s0, s1 = sorted((np.dot(w.p0 - m.p0, d), np.dot(w.p1 - m.p0, d)))
            if s1 < -2.0 or s0 > m.length_m + 2.0:
                continue  # same plane, but not touching
            if dist < best_d:
                best, best_d = m, dist
        return best

    def confirmed(self, near_xy: np.ndarray, radius_m: float = 150.0) -> list[Wall]:
        """Walls seen in enough frames (or long enough) near a position."""
        out = []
        for w in self.walls:
            mid = 0.5 * (w.p0 + w.p1)
            if np.linalg.norm(mid - near_xy) > radius_m:
                continue
            if w.hits >= self.cfg.min_hits or w.length_m >= self.cfg.long_wall_m:
                out.append(w)
        return out


def as_walls(walls: list[Wall], default_height_m: float) -> Walls:
    """Detected walls as a ``citymodel.mesh.Walls`` block (for the reflection geometry), with
    their extended heights (``default_height_m`` where none was set)."""
    if not walls:
        z = np.zeros((0, 2))
        return Walls(z, z, np.zeros(0), np.zeros(0), np.zeros((0, 3)), np.zeros(0, int))
    p0 = np.array([w.p0 for w in walls])
    p1 = np.array([w.p1 for w in walls])
    # Orient each segment so that the normal is on its right (the convention of Walls).
    nrm = np.array([w.normal for w in walls])
    d = p1 - p0
    right = np.column_stack([d[:, 1], -d[:, 0]])
    flip = np.einsum("ij,ij->i", right, nrm[:, :2]) < 0
    p0[flip], p1[flip] = p1[flip].copy(), p0[flip].copy()
    z0 = np.array([min(w.z0, 0.0) for w in walls])
    z1 = np.array([w.height_m if w.height_m is not None else default_height_m for w in walls])
    return Walls(p0, p1, z0, z1, nrm, np.arange(len(walls)))
