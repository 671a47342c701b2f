"""The perception front end: LiDAR frames in, a map of building walls, NLOS decisions out.

    frame (LiDAR) -> segmentation -> building surfaces -> ENU (pose) -> height extension
                  -> wall map -> top edges from the antenna -> NLOS / reflector per satellite

It sees only LiDAR points, the pose estimate and (optionally) a city model for heights, never
the simulator's world or labels. Bad frames (empty, NaN, no ground) are skipped with a logged
reason; decisions then use the walls already mapped, or none (uncorrected measurements).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from ..citymodel.mesh import Walls
from .height import HeightSource
from .nlos import NlosConfig, NlosDecision, decide
from ..lidar.budget import every_kth_line
from .segmentation import SegmentationConfig, clean, cluster_points, ground_mask
from .surfaces import SurfaceConfig, Wall, WallMap, as_walls, transform_walls, walls_in_cluster

log = logging.getLogger("pgnss_graph.perception")


#: a wall whose highest point is this far (rad) below the frame's top beam had its roof edge
#: seen. Half a degree: less than the beam spacing of 16-64-beam sensors near their top beam
#: (2 deg for a VLP-16), more than the elevation noise of a return. A denser sensor's wall just
#: under the top beam counts as cut off, which keeps the default height (the old rule).
ROOF_SEEN_MARGIN_RAD = float(np.deg2rad(0.5))


@dataclass
class FrameWalls:
    """What one frame gave: walls in the sensor frame, the number of points used, and the
    elevation of the frame's top beam (rad, sensor frame; None for an empty frame)."""

    walls: list[Wall]
    n_points: int
    n_clusters: int
    reason: str = ""
    top_beam_el_rad: float | None = None


def top_beam_elevation(points_sensor: np.ndarray) -> float:
    """Elevation (rad, sensor frame) of the frame's top beam, from its returns: the 99.95th
    percentile of the points' elevations (a few spurious returns above it do not count). In
    the sensor's own frame this is the field of view's upper limit wherever something returned
    there, whatever the sensor and however the vehicle pitches; where the top beam returned
    nothing the limit is underestimated, which only makes walls count as cut off."""
    # every second point, and the quantile taken on tan(el) (arctan is monotonic): a fifth of
    # the cost of every point's arctan2, the same beam
    p = np.asarray(points_sensor, float)[::2]
    tan_el = p[:, 2] / np.maximum(np.hypot(p[:, 0], p[:, 1]), 1e-9)
    k = min(tan_el.size - 1, int(np.floor(0.9995 * (tan_el.size - 1))))
    return float(np.arctan(np.partition(tan_el, k)[k]))


def detect_walls(points_sensor: np.ndarray, seg: SegmentationConfig, surf: SurfaceConfig,
                 ring: np.ndarray | None = None) -> FrameWalls:
    """Building walls in one frame (sensor frame, (n, 3) metres). ``ring``: (n,) the scan line of
    each point, where known; a sensor with more than ``seg.max_lines`` lines is thinned to every
    k-th line (``lidar.budget.every_kth_line``). Never raises on bad data: see ``reason``."""
    pts = np.asarray(points_sensor, float).reshape(-1, 3)
    if ring is not None and np.shape(ring) == (len(pts),):
        keep = every_kth_line(ring, seg.max_lines)
        if keep is not None:
            pts = pts[keep]
    p = clean(pts, seg.max_range_m)
    if len(p) < 100:
        return FrameWalls([], len(p), 0, f"frame has {len(p)} valid points (empty or NaN)")
    gmask, plane = ground_mask(p, seg)
    reason = "" if plane is not None else "no ground plane found (all points clustered)"
    clusters = cluster_points(p[~gmask], seg)
    walls = [w for c in clusters for w in walls_in_cluster(c, surf)]
    top = top_beam_elevation(p)
    for w in walls:
        # cut off by the field of view (its height unknown) or ending below it (roof edge seen)
        w.roof_seen = bool(w.top_el_rad < top - ROOF_SEEN_MARGIN_RAD)
    return FrameWalls(walls, len(p), len(clusters), reason, top)


@dataclass
class PerceptionFrontEnd:
    heights: HeightSource
    R_body_lidar: np.ndarray
    t_body_lidar_m: np.ndarray
    fov_top_deg: float = 10.0
    seg: SegmentationConfig = field(default_factory=SegmentationConfig)
    surf: SurfaceConfig = field(default_factory=SurfaceConfig)
    nlos: NlosConfig = field(default_factory=NlosConfig)
    max_wall_age_s: float = 30.0

    def __post_init__(self) -> None:
        self.map = WallMap(self.surf)
        self.last_update_s: float | None = None
        self.skipped: list[str] = []

    def update(self, points_lidar: np.ndarray, t_s: float, R_enu_body: np.ndarray,
               t_enu_body_m: np.ndarray) -> FrameWalls:
        """Add one frame taken at pose T_enu_body."""
        return self.update_walls(detect_walls(points_lidar, self.seg, self.surf), t_s, R_enu_body, t_enu_body_m)

    def update_walls(self, fw: FrameWalls, t_s: float, R_enu_body: np.ndarray,
                     t_enu_body_m: np.ndarray) -> FrameWalls:
        """Add the walls one frame gave (sensor frame; ``fw`` is not modified) at pose T_enu_body."""
        if fw.reason:
            self.skipped.append(f"t={t_s:.1f}: {fw.reason}")
            log.info("perception: t=%.1f: %s", t_s, fw.reason)
        r_el = R_enu_body @ self.R_body_lidar
        t_el = R_enu_body @ self.t_body_lidar_m + t_enu_body_m
        enu = transform_walls(fw.walls, r_el, t_el)
        for w in enu:
            self.heights.extend(w, t_el, self.fov_top_deg)
        self.map.add(enu, t_s)
        if fw.walls:
            self.last_update_s = t_s
        return fw

    def walls_near(self, antenna_enu_m: np.ndarray) -> Walls:
        return as_walls(self.map.confirmed(np.asarray(antenna_enu_m)[:2]), self.heights.default_height_m)

    def decide(self, t_s: float, antenna_enu_m: np.ndarray, sat_dir_enu: np.ndarray,
               sat_az_rad: np.ndarray, sat_el_rad: np.ndarray) -> NlosDecision:
        """NLOS decisions at an epoch; no walls (or only stale ones) -> everything LOS."""
        fresh = self.last_update_s is not None and t_s - self.last_update_s <= self.max_wall_age_s
        walls = self.walls_near(antenna_enu_m) if fresh else as_walls([], self.heights.default_height_m)
        return decide(walls, antenna_enu_m, sat_dir_enu, sat_az_rad, sat_el_rad, self.nlos)
