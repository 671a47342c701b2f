"""LiDAR frame segmentation: ground removal, Euclidean clustering, oriented bounding boxes.

Open3D does the clustering (voxel grid, DBSCAN); the ground plane comes from the deterministic
RANSAC of ``plane_fit``. Clusters are summarised by the bounding box of Wen et al. eq. (1),
U = [x, y, z, roll, pitch, yaw, len, wid, hei], with the box upright (roll = pitch = 0, as the
sensor is kept level to within a few degrees) and yaw from
the principal axis of the cluster's horizontal footprint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict

from ..open3d_loader import open3d
from .plane_fit import ransac_plane


class SegmentationConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    voxel_m: float = 0.25
    ground_distance_m: float = 0.25
    ground_max_tilt_deg: float = 10.0
    cluster_eps_m: float = 0.9
    cluster_min_points: int = 8
    max_range_m: float = 80.0
    # a denser sensor's walls are detected on every k-th of its lines, k = floor(lines / max_lines)
    # (``lidar.budget``): clustering and plane fits cost what the 32-beam sensor the defaults
    # were chosen on costs. None: every line.
    max_lines: int | None = 32


@dataclass
class Cluster:
    """Points of one cluster (sensor frame) and its box U (Wen eq. 1)."""

    points: np.ndarray
    box: np.ndarray  # [x, y, z, roll, pitch, yaw, len, wid, hei]

    @property
    def length_m(self) -> float:
        return float(self.box[6])

    @property
    def height_m(self) -> float:
        return float(self.box[8])


def clean(points: np.ndarray, max_range_m: float) -> np.ndarray:
    """Finite points within range (NaN/inf returns and ranges beyond max dropped)."""
    p = np.asarray(points, float).reshape(-1, 3)
    ok = np.isfinite(p).all(axis=1)
    p = p[ok]
    return p[np.linalg.norm(p, axis=1) <= max_range_m]


def ground_mask(points: np.ndarray, cfg: SegmentationConfig) -> tuple[np.ndarray, np.ndarray | None]:
    """Points on the road surface (RANSAC plane, near-horizontal, below the sensor).

    Returns (mask, plane [a, b, c, d] with a x + b y + c z + d = 0 and c > 0), or an all-False
    mask and None when no ground plane is found (frame with no ground: all points kept).
    """
    n = len(points)
    if n < 50:
        return np.zeros(n, bool), None
    low = points[:, 2] < np.percentile(points[:, 2], 60)
    try:
        plane, _ = ransac_plane(points[low], cfg.ground_distance_m, 200)
    except ValueError:
        return np.zeros(n, bool), None
    if plane[2] < 0:
        plane = -plane
    tilt = np.degrees(np.arccos(min(1.0, abs(plane[2]) / np.linalg.norm(plane[:3]))))
    if tilt > cfg.ground_max_tilt_deg or plane[3] < 0:  # must be horizontal and below the sensor
        return np.zeros(n, bool), None
    d = (points @ plane[:3] + plane[3]) / np.linalg.norm(plane[:3])
    return d < cfg.ground_distance_m, plane


def cluster_points(points: np.ndarray, cfg: SegmentationConfig) -> list[Cluster]:
    """DBSCAN clusters of (voxel-downsampled) non-ground points, with their boxes."""
    o3d = open3d()
    if len(points) < cfg.cluster_min_points:
        return []
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).voxel_down_sample(cfg.voxel_m)
    p = np.asarray(pc.points)
    labels = np.asarray(pc.cluster_dbscan(cfg.cluster_eps_m, cfg.cluster_min_points))
    # each cluster's points in the cloud's order (a stable sort by label), without a pass over
    # all points per cluster
    order = np.argsort(labels, kind="stable")
    starts = np.searchsorted(labels[order], np.arange(labels.max() + 2 if labels.size else 0))
    out = []
    for lab in range(len(starts) - 1):
        q = p[order[starts[lab]:starts[lab + 1]]]
        if len(q) < cfg.cluster_min_points:
            continue
        out.append(Cluster(q, upright_box(q)))
    return out


def upright_box(q: np.ndarray) -> np.ndarray:
    """Upright oriented box [x, y, z, roll, pitch, yaw, len, wid, hei] of points (n, 3)."""
    xy = q[:, :2] - q[:, :2].mean(axis=0)
    if len(q) >= 3:
        # np.cov(xy.T)'s arithmetic (it centres again), without its overhead
        X = xy.T - xy.T.mean(axis=1, keepdims=True)
        C = X @ X.T
        C *= 1.0 / (len(q) - 1)
        _, vecs = np.linalg.eigh(C)
        major = vecs[:, -1]
    else:
        major = np.array([1.0, 0.0])
    yaw = float(np.arctan2(major[1], major[0]))
    c, s = np.cos(yaw), np.sin(yaw)
    local = xy @ np.array([[c, -s], [s, c]])
    lo, hi = local.min(axis=0), local.max(axis=0)
    mid = 0.5 * (lo + hi)
    centre_xy = q[:, :2].mean(axis=0) + np.array([[c, -s], [s, c]]) @ mid
    z0, z1 = q[:, 2].min(), q[:, 2].max()
    return np.array([centre_xy[0], centre_xy[1], 0.5 * (z0 + z1), 0.0, 0.0, yaw,
                     hi[0] - lo[0], hi[1] - lo[1], z1 - z0])
