"""KITTI odometry ground truth: pose files and the LiDAR-to-camera transform.

A KITTI pose file has one row per frame with the 12 values of a 3 x 4 matrix (row-major): the
pose of the left camera (cam0) in the frame of the first pose. The Velodyne's pose follows from
the ``Tr`` entry of the sequence's ``calib.txt`` (velo -> cam0, also 12 row-major values):

    T_world_velo(k) = T_world_cam0(k) . Tr,   T_vi_vj = Tr^-1 . T_cam0(i)^-1 . T_cam0(j) . Tr
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputFileError


def se3_from_row(values) -> np.ndarray:
    """(4, 4) transform from 12 row-major values of a 3 x 4 matrix."""
    v = np.asarray(values, float).ravel()
    if v.size != 12 or not np.isfinite(v).all():
        raise ValueError(f"a KITTI 3 x 4 transform needs 12 finite values, got {v.size}")
    T = np.eye(4)
    T[:3, :4] = v.reshape(3, 4)
    return T


def read_kitti_poses(path: str | Path) -> np.ndarray:
    """(n, 4, 4) poses of a KITTI pose file (12 values per line)."""
    p = Path(path)
    if not p.exists():
        raise InputFileError(p, "KITTI pose file not found")
    rows = []
    for i, line in enumerate(p.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            v = [float(x) for x in line.split()]
        except ValueError:
            raise InputFileError(p, "not a number in a KITTI pose row", line=i) from None
        if len(v) != 12:
            raise InputFileError(p, f"{len(v)} values, a KITTI pose row has 12 (3 x 4 matrix)", line=i)
        if not np.all(np.isfinite(v)):
            raise InputFileError(p, "non-finite value in a KITTI pose row", line=i)
        rows.append(v)
    if not rows:
        raise InputFileError(p, "no poses in the file")
    out = np.tile(np.eye(4), (len(rows), 1, 1))
    out[:, :3, :4] = np.array(rows).reshape(-1, 3, 4)
    return out


def lidar_relative_pose(T_cam_i: np.ndarray, T_cam_j: np.ndarray, Tr_cam_velo: np.ndarray) -> np.ndarray:
    """(4, 4) pose of the Velodyne at j in the Velodyne frame at i, from cam0 poses and ``Tr``."""
    Tr = np.asarray(Tr_cam_velo, float)
    return np.linalg.inv(Tr) @ np.linalg.inv(T_cam_i) @ T_cam_j @ Tr


__all__ = ["se3_from_row", "read_kitti_poses", "lidar_relative_pose"]
