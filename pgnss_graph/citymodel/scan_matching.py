"""Scan-to-model matching: an absolute LiDAR pose from ICP against the city model.

The model is sampled into a point cloud with exact normals: façades of the extruded footprints
(up to ``max_wall_height_m`` above their base, as a street-level LiDAR sees no higher) and, when
``ground`` is set, the ground between the buildings (``ground.GroundModel``: local planes through
the footprints' bases, so a model with terrain gives sloping streets).
A scan is projected with the initial guess (GNSS or the previous estimate), registered by
Open3D's point-to-plane ICP with a Tukey kernel (cars, trees and people are not in the map),
coarse to fine, and the result is gated (Shetty & Gao, Fig. 5 shows ICP sliding along
featureless walls and falling into local minima):

- fitness (share of scan points with a model point within the final correspondence distance,
  0.35 for OSM-grade maps and cluttered streets -- an exact map supports a much higher
  threshold),
- structure share (of the scan points standing above the model's ground, the share within the
  final correspondence distance of a modelled wall, ``min_structure_share``): ground points
  match at any horizontal offset, so on their own they can carry a wrong local minimum past the
  fitness gate; counted among the points the ground does not explain, the share does not depend
  on how much of the scan is road (a LiDAR's field of view); a search for the start ranks its
  candidates by wall fitness (the share of the whole scan on walls) for the same reason,
- inlier RMSE (relative to the final correspondence distance: a uniform spread of residuals
  within it gives 0.58),
- jump: the distance between the guess and the match (horizontal: the guess's height is first
  levelled on the model's ground),
- the number of scan features (``lidar.features``) that lie on the model (``min_features``).

The information of the matched features (``ModelMatch.info_map``) shows which directions the
scene constrains; the gate on it (``max_sigma_m``: a match whose largest standard deviation
exceeds it constrains too little to be a prior) needs the calibrated covariance
(``calibration``), so the caller applies it (``fusion.frontend.LidarFrontEnd.match``).

Everything is in the map (ENU) frame of the footprints.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict
import shapely
from scipy.spatial import cKDTree

from ..open3d_loader import open3d
from ..lidar.features import Features, FeatureSettings, SURFACE, feature_information
from .footprints import Footprint
from .ground import GroundModel
from .mesh import extrude


class MatchSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    spacing_m: float = 0.75
    max_wall_height_m: float = 25.0
    # On a hilly drive whose map carries the terrain with 0.5 m of error (physics: current) the
    # ground misleads ICP, whose points it outnumbers: short drive fusion_fixed_lag 1.21 m with
    # it, 0.40 m without (GNSS alone 0.65 m). The wave-1 (flat) default keeps it for now.
    ground: bool = True
    ground_spacing_m: float = 1.5
    radius_m: float = 50.0
    scan_voxel_m: float = 0.8
    max_correspondence_m: tuple[float, ...] = (4.0, 1.6, 0.8)
    # ICP iterations per level (with the convergence stop below): on the calibration canyon 10
    # match as well as 15 (fusion 0.883 vs 0.862 m zero-delay, 0.744 vs 0.740 m smoothed) in 80 %
    # of the time
    iterations: int = 10
    # ICP stops when fitness and RMSE change by less than this (relative): on the built-in canyon
    # 1e-4 matches as often and as well as running the 15 iterations out, in 2/3 of the time
    relative_change: float = 1e-4
    tukey_k_m: float = 0.5
    min_fitness: float = 0.35
    # the ground fits at any horizontal offset, so on a hilly map a wrong minimum passed
    # min_fitness on ground alone (fitness 0.36-0.38, 15-29 m off). The gate is on what the walls
    # explain of the points the ground does not (structure share): 0.31 is the 2.5 % quantile of
    # the calibration canyon's correct matches (error < 2 m; median 0.48). The share of the whole
    # scan on walls (min_wall_fitness, the gate before, 0.25 there) depends on how much of the
    # scan is road: a 64-beam LiDAR that sees 2 degrees up (family_midtown, never tuned on) put
    # its correct matches' median at 0.20 and every match under 0.25, while their structure share
    # is the calibration canyon's (median 0.48, 2.5 % quantile 0.30).
    min_structure_share: float = 0.31
    min_wall_fitness: float = 0.0
    max_rmse_ratio: float = 0.65  # inlier RMSE / final correspondence distance
    max_jump_m: float = 8.0
    feature_inlier_m: float = 0.4
    min_features: int = 30
    max_sigma_m: float = 3.0
    # starts of a search this far apart: the farthest point from a start of the grid, step / sqrt(2),
    # stays within the coarse level's first correspondence distance (4 m). Measured on the short
    # drive's UKF start: 8 m steps miss the basin (14.2 m mean), 5.5 and 4 m find it (7.0 m).
    search_step_m: float = 5.5
    search_keep: int = 4  # starts of a search that run in full after the coarse screen


@dataclass
class ModelMatch:
    """Result of one scan-to-model match.

    Attributes
    ----------
    ok : passed every gate
    reason : why not ('' when ok)
    T_map_lidar : (4, 4) matched LiDAR pose in the map frame
    fitness, rmse_m, jump_m : ICP quality and distance from the guess
    wall_fitness : share of the scan's points within the final correspondence distance of a
        modelled wall (the ground left out: it fits at any horizontal offset)
    structure_share : of the points above the model's ground, the share on a modelled wall
    info_map : (3, 3) feature information (before calibration) of the matched features, map frame
    n_features : features with a model correspondence
    """

    ok: bool
    reason: str
    T_map_lidar: np.ndarray
    fitness: float = 0.0
    rmse_m: float = float("inf")
    jump_m: float = float("inf")
    wall_fitness: float = 0.0
    structure_share: float = 0.0
    info_map: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    n_features: int = 0


class ModelCloud:
    """The city model as a point cloud with normals, for ICP."""

    def __init__(self, footprints: list[Footprint], s: MatchSettings | None = None) -> None:
        self.s = s or MatchSettings()
        pts, nrm = _sample_walls(footprints, self.s.spacing_m, self.s.max_wall_height_m)
        self._wall_tree = cKDTree(pts) if len(pts) else None
        if self.s.ground and footprints:
            gp, gn = _sample_ground(footprints, self.s.ground_spacing_m, pad_m=self.s.radius_m)
            pts = np.vstack([pts, gp])
            nrm = np.vstack([nrm, gn])
        self.points = pts
        self.normals = nrm
        self.ground = GroundModel(footprints) if self.s.ground and footprints else None
        self._tree = cKDTree(pts[:, :2]) if len(pts) else None

    def __len__(self) -> int:
        return int(len(self.points))

    def wall_share(self, pts_map_m: np.ndarray, dist_m: float) -> float:
        """Share of the points (n, 3), map frame, within ``dist_m`` of a wall sample."""
        return float(np.mean(self.on_walls(pts_map_m, dist_m))) if len(pts_map_m) else 0.0

    def on_walls(self, pts_map_m: np.ndarray, dist_m: float) -> np.ndarray:
        """(n,) bool: points (map frame) within ``dist_m`` of a wall sample."""
        if self._wall_tree is None or len(pts_map_m) == 0:
            return np.zeros(len(pts_map_m), bool)
        d, _ = self._wall_tree.query(pts_map_m, k=1, distance_upper_bound=dist_m)
        return np.isfinite(d)

    def structure_share(self, pts_map_m: np.ndarray, dist_m: float) -> float:
        """Share of the points standing above the model's ground (more than ``dist_m``) that lie
        within ``dist_m`` of a wall: what the walls explain of what the ground does not. Unlike
        :meth:`wall_share` it does not depend on how much of the scan is ground (a LiDAR that sees
        2 degrees up returns mostly road); without a ground model, :meth:`wall_share`."""
        if self.ground is None or len(pts_map_m) == 0:
            return self.wall_share(pts_map_m, dist_m)
        p = np.asarray(pts_map_m, float)
        above = p[:, 2] - self.ground.height_m(p[:, :2]) > dist_m
        if not above.any():
            return 0.0
        return float(np.mean(self.on_walls(p[above], dist_m)))

    def near(self, xy: np.ndarray, radius_m: float) -> np.ndarray:
        if self._tree is None:
            return np.zeros(0, int)
        return np.asarray(self._tree.query_ball_point(np.asarray(xy, float)[:2], radius_m), int)


def _sample_walls(footprints, spacing, max_h) -> tuple[np.ndarray, np.ndarray]:
    _, walls = extrude(footprints)
    pts, nrm = [], []
    for i in range(len(walls)):
        L = float(walls.length_m[i])
        top = min(float(walls.z1[i]), float(walls.z0[i]) + max_h)
        s = (np.arange(max(int(L / spacing), 1)) + 0.5) * (L / max(int(L / spacing), 1))
        z = np.arange(float(walls.z0[i]) + 0.5 * spacing, top, spacing)
        if z.size == 0:
            continue
        d = (walls.p1[i] - walls.p0[i]) / max(L, 1e-9)
        ss, zz = np.meshgrid(s, z)
        xy = walls.p0[i] + ss.reshape(-1, 1) * d
        pts.append(np.column_stack([xy, zz.ravel()]))
        nrm.append(np.tile(walls.normal[i], (xy.shape[0], 1)))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.vstack(pts), np.vstack(nrm)


def _sample_ground(footprints, spacing, pad_m) -> tuple[np.ndarray, np.ndarray]:
    """Ground samples between the footprints and their normals (up the local slope)."""
    allxy = np.vstack([f.xy_m for f in footprints])
    lo, hi = allxy.min(axis=0) - pad_m, allxy.max(axis=0) + pad_m
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], spacing), np.arange(lo[1], hi[1], spacing))
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    inside = np.zeros(len(xy), bool)
    for f in footprints:
        inside |= shapely.contains_xy(shapely.Polygon(f.xy_m), xy[:, 0], xy[:, 1])
    xy = xy[~inside]
    ground = GroundModel(footprints)
    z = ground.height_m(xy)
    if ground.flat:
        return np.column_stack([xy, z]), np.tile([0.0, 0.0, 1.0], (len(xy), 1))
    h = 0.5 * spacing
    gx_ = (ground.height_m(xy + [h, 0.0]) - ground.height_m(xy - [h, 0.0])) / (2 * h)
    gy_ = (ground.height_m(xy + [0.0, h]) - ground.height_m(xy - [0.0, h])) / (2 * h)
    nrm = np.column_stack([-gx_, -gy_, np.ones(len(xy))])
    return np.column_stack([xy, z]), nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def _level_on_ground(T: np.ndarray, pts: np.ndarray, ground_z_m: float) -> np.ndarray:
    """The guess with its height moved so the scan's ground (the low points within 15 m) lies on
    the model's ground: GNSS heights are often off by more than the ICP's reach."""
    q = pts @ T[:3, :3].T  # levelled by the guess's attitude, translation aside
    near = np.hypot(q[:, 0], q[:, 1]) < 15.0
    if near.sum() < 50:
        return T
    z = q[near, 2]
    low = z[z < np.percentile(z, 30)]
    out = T.copy()
    out[2, 3] = ground_z_m - float(np.median(low))
    return out


def match_scan(model: ModelCloud, scan_lidar_m: np.ndarray, T_map_lidar_guess: np.ndarray,
               features: Features | None = None, feat_settings: FeatureSettings | None = None,
               levels: tuple[float, ...] | None = None) -> ModelMatch:
    """Register a scan (LiDAR frame, (n, 3)) against the model from an initial guess.

    ``levels``: correspondence distances to run (default ``max_correspondence_m``, coarse to fine;
    a search screens its starts with the coarsest alone)."""
    o3d = open3d()
    s = model.s
    reg = o3d.pipelines.registration
    T0 = np.asarray(T_map_lidar_guess, float)
    pts = np.asarray(scan_lidar_m, float)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 100:
        return ModelMatch(False, f"scan has {len(pts)} finite points", T0)
    idx = model.near(T0[:3, 3], s.radius_m)
    if idx.size < 1000:
        return ModelMatch(False, f"only {idx.size} model points within {s.radius_m:.0f} m of the guess", T0)
    if model.ground is not None:
        T0 = _level_on_ground(T0, pts, float(model.ground.height_m(T0[:2, 3])[0]))
    tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model.points[idx]))
    tgt.normals = o3d.utility.Vector3dVector(model.normals[idx])
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(s.scan_voxel_m)
    T = T0.copy()
    res = None
    for dist in (levels or s.max_correspondence_m):
        est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=max(s.tukey_k_m, 0.5 * dist)))
        res = reg.registration_icp(src, tgt, dist, T, est,
                                   reg.ICPConvergenceCriteria(relative_fitness=s.relative_change,
                                                              relative_rmse=s.relative_change,
                                                              max_iteration=s.iterations))
        T = np.asarray(res.transformation)
    fitness, rmse = float(res.fitness), float(res.inlier_rmse)
    jump = float(np.linalg.norm(T[:2, 3] - T0[:2, 3]))
    final_m = (levels or s.max_correspondence_m)[-1]
    finite = np.isfinite(T).all()
    P = np.asarray(src.points) @ T[:3, :3].T + T[:3, 3] if finite else None
    wall = model.wall_share(P, final_m) if finite else 0.0
    out = ModelMatch(True, "", T, fitness, rmse, jump, wall,
                     structure_share=model.structure_share(P, final_m) if finite else 0.0)
    if not finite:
        out.ok, out.reason = False, "ICP returned a non-finite pose"
    elif fitness < s.min_fitness:
        out.ok, out.reason = False, f"fitness {fitness:.2f} < {s.min_fitness}"
    elif out.structure_share < s.min_structure_share:
        out.ok, out.reason = False, (f"structure share {out.structure_share:.2f} < {s.min_structure_share} "
                                     "(points above the ground on modelled walls)")
    elif wall < s.min_wall_fitness:
        out.ok, out.reason = False, f"wall fitness {wall:.2f} < {s.min_wall_fitness}"
    elif rmse > s.max_rmse_ratio * final_m:
        out.ok, out.reason = False, (f"inlier RMSE {rmse:.2f} m > {s.max_rmse_ratio} x the "
                                     f"{final_m} m correspondence distance")
    elif jump > s.max_jump_m:
        out.ok, out.reason = False, f"jump {jump:.1f} m from the guess > {s.max_jump_m} m"
    if features is not None:
        f = features.transformed(T[:3, :3], T[:3, 3])
        out.n_features, out.info_map = _matched_information(model, idx, f, feat_settings)
        if out.ok and out.n_features < s.min_features:
            out.ok, out.reason = False, f"{out.n_features} features match the model (< {s.min_features})"
    return out


def _matched_information(model: ModelCloud, idx: np.ndarray, f: Features,
                         feat_settings: FeatureSettings | None) -> tuple[int, np.ndarray]:
    """(count, summed information (3, 3)) of the features (map frame) that lie on the model.

    The model is a set of samples (``spacing_m`` apart on walls, ``ground_spacing_m`` on the
    ground), so a feature exactly on a model surface can be half a sample diagonal from the
    nearest sample: candidates are searched that far beyond ``feature_inlier_m``, and a feature
    matches when its distance to the sample's plane is within ``feature_inlier_m``. A surface
    must also agree with the model's normal there (|cos| > 0.8, the nearest agreeing sample is
    taken); an edge needs only to lie on the model.

    A matched surface constrains the pose along the normal of the model plane it lies on (what
    point-to-plane ICP used), so that normal, not the scan's own estimate, enters eqs. (7)-(8):
    a scan normal leaning by up to the 37 deg the agreement test lets through would leak the
    small across-wall variance into the along-wall direction, and a featureless corridor would
    look constrained along its axis (Fig. 5).
    """
    s = model.s
    if len(f) == 0 or idx.size == 0:
        return 0, np.zeros((3, 3))
    mp, mn = model.points[idx], model.normals[idx]
    spacing = max(s.spacing_m, s.ground_spacing_m) if s.ground else s.spacing_m
    reach = s.feature_inlier_m + 0.5 * np.sqrt(2.0) * spacing
    k = min(8, len(mp))
    dd, nn = cKDTree(mp).query(f.points, k=k, distance_upper_bound=reach)
    dd, nn = dd.reshape(len(f), k), nn.reshape(len(f), k)
    found = np.isfinite(dd)
    nn = np.where(found, nn, 0)
    surface = f.kind == SURFACE
    agree = np.abs(np.einsum("fj,fkj->fk", f.axis, mn[nn])) > 0.8
    usable = found & np.where(surface[:, None], agree, True)
    first = np.argmax(usable, axis=1)            # nearest usable candidate (rows are sorted)
    hit = usable[np.arange(len(f)), first]
    j = nn[np.arange(len(f)), first]
    normal = mn[j]
    hit &= np.abs(np.einsum("ij,ij->i", f.points - mp[j], normal)) <= s.feature_inlier_m
    axis = np.where(surface[:, None], normal, f.axis)
    matched = Features(f.points, f.kind, axis, f.range_m).subset(hit)
    return int(hit.sum()), feature_information(matched, feat_settings)


__all__ = ["MatchSettings", "ModelMatch", "ModelCloud", "match_scan"]
