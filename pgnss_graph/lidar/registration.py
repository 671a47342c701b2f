"""Registration of one isolated pair of scans (Open3D point-to-plane ICP).

Why not KISS-ICP (:func:`~pgnss_graph.lidar.odometry.run_kiss_icp`) for a pair? KISS-ICP is
built for sequences: each frame is matched point-to-point against a voxel map of the frames
before it, from a constant-velocity prediction, with a correspondence threshold that adapts over
the first frames. Given only two frames, the map is the first scan alone, the prediction is the
identity and the threshold is still its initial guess. On the two real KITTI 00 pairs against
their ground truth (``examples/kitti_scan_pairs.py``, deskew off, KISS-ICP 1.x defaults) that gives
errors of 3.2 cm / 0.03 deg (94->95) and 0.9 cm / 0.13 deg (198->199): the rotation misses a
0.1 deg bound. Point-to-plane ICP uses the planar structure of a street scan (ground, façades):
on the same pairs 0.5 cm / 0.01 deg and 1.5 cm / 0.04 deg with the defaults below, and under
2 cm / 0.06 deg for voxel sizes 0.2-0.5 m and maximum ranges 60-80 m.

The pair is registered coarse to fine: normals from a hybrid radius/k-NN search, then ICP with
shrinking correspondence distances, each stage starting where the previous one stopped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..open3d_loader import open3d


class PairRegistrationSettings(BaseModel):
    """Point-to-plane ICP options for :func:`register_pair`."""

    model_config = ConfigDict(extra="forbid")

    voxel_size_m: float = Field(0.3, gt=0)
    min_range_m: float = Field(3.0, ge=0)
    max_range_m: float = Field(80.0, gt=0)
    normal_radius_voxels: float = Field(3.0, gt=0)
    normal_max_nn: int = Field(30, ge=3)
    # correspondence distances of the stages, in voxels (coarse to fine)
    stages_voxels: tuple[float, ...] = (4.0, 2.0, 1.0)
    max_iterations: int = Field(50, ge=1)
    min_points: int = Field(500, ge=10)


@dataclass
class PairRegistration:
    """Result of :func:`register_pair`.

    Attributes
    ----------
    T_target_source : (4, 4) pose of the source scan in the target scan's frame
        (p_target = T_target_source @ p_source)
    fitness : fraction of source voxels with a correspondence at the last stage
    inlier_rmse_m : RMS point-to-plane residual of those correspondences
    n_source, n_target : points after range filtering and voxelisation
    """

    T_target_source: np.ndarray
    fitness: float
    inlier_rmse_m: float
    n_source: int
    n_target: int


def _cloud(points: np.ndarray, name: str, s: PairRegistrationSettings):
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} scan must be an (n, 3) array of x, y, z, got shape {p.shape}")
    ok = np.isfinite(p).all(axis=1)
    r = np.linalg.norm(np.where(ok[:, None], p, 0.0), axis=1)
    ok &= (r >= s.min_range_m) & (r <= s.max_range_m)
    if ok.sum() < s.min_points:
        raise ValueError(f"{name} scan has {int(ok.sum())} finite points within {s.min_range_m:g}-"
                         f"{s.max_range_m:g} m (< {s.min_points}): nothing to register")
    o3d = open3d()
    c = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p[ok])).voxel_down_sample(s.voxel_size_m)
    c.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
        radius=s.normal_radius_voxels * s.voxel_size_m, max_nn=s.normal_max_nn))
    return c


def register_pair(source: np.ndarray, target: np.ndarray, initial: np.ndarray | None = None,
                  settings: PairRegistrationSettings | None = None) -> PairRegistration:
    """Register ``source`` (n, 3) onto ``target`` (m, 3), both in their own sensor frames.

    ``initial`` is a guess of T_target_source (identity when None: consecutive scans).
    Raises ValueError when a scan has too few usable points.
    """
    s = settings or PairRegistrationSettings()
    o3d = open3d()
    reg = o3d.pipelines.registration
    src = _cloud(source, "source", s)
    tgt = _cloud(target, "target", s)
    T = np.eye(4) if initial is None else np.asarray(initial, float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"initial must be a finite (4, 4) transform, got shape {T.shape}")
    res = None
    for k in s.stages_voxels:
        res = reg.registration_icp(src, tgt, k * s.voxel_size_m, T,
                                   reg.TransformationEstimationPointToPlane(),
                                   reg.ICPConvergenceCriteria(1e-8, 1e-8, s.max_iterations))
        T = np.asarray(res.transformation)
    return PairRegistration(T.copy(), float(res.fitness), float(res.inlier_rmse), len(src.points),
                            len(tgt.points))


__all__ = ["PairRegistrationSettings", "PairRegistration", "register_pair"]
