"""LiDAR frames from files: KITTI ``.bin`` folders, PCD files, and (dispatching) ROS bags.

Every source yields :class:`~pgnss_graph.datasets.rosbag_source.PointCloudFrame` (stamp in UTC
Unix nanoseconds, sensor-frame points, per-point times when the format has them), so odometry
and scan matching do not care where the frames came from.

- KITTI velodyne: float32 (x, y, z, reflectance) records. Stamps from a ``times.txt`` (seconds
  from the sequence start, one line per scan, as KITTI ships it) when given or found next to
  the folder, else from the scan index and ``rate_hz``. KITTI scans carry no per-point time.
- PCD: read by Open3D (any field layout; x, y, z are used); stamps from the order of the files
  and ``rate_hz``.
- Bags: ROS1 or ROS2 through ``rosbags`` (:func:`iter_pointclouds`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from ..open3d_loader import open3d
from ..errors import InputFileError
from .rosbag_source import PointCloudFrame, iter_pointclouds


def iter_kitti_bins(folder: str | Path, times_file: str | Path | None = None, rate_hz: float = 10.0,
                    t0_ns: int = 0) -> Iterator[PointCloudFrame]:
    """Frames of a folder of KITTI ``NNNNNN.bin`` scans, in file-name order."""
    d = Path(folder)
    if not d.is_dir():
        raise InputFileError(d, "KITTI scan folder not found" if not d.exists() else
                             "not a folder (KITTI scans are read from a folder of NNNNNN.bin files)")
    files = sorted(d.glob("*.bin"))
    if not files:
        raise InputFileError(d, "no KITTI .bin scans in this folder")
    times = _kitti_times(d, times_file, len(files))
    for i, f in enumerate(files):
        raw = f.read_bytes()
        if len(raw) % 16:
            raise InputFileError(f, f"{len(raw)} bytes is not a whole number of 16-byte KITTI records "
                                    "(float32 x, y, z, reflectance): truncated or not a KITTI scan")
        rec = np.frombuffer(raw, dtype="<f4").reshape(-1, 4)
        t_s = times[i] if times is not None else i / rate_hz
        fields = np.zeros(len(rec), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
        for k, name in enumerate(("x", "y", "z", "intensity")):
            fields[name] = rec[:, k]
        yield PointCloudFrame(t0_ns + int(round(t_s * 1e9)), rec[:, :3].astype(np.float64), None, fields)


def _kitti_times(d: Path, times_file, n: int) -> np.ndarray | None:
    cand = [Path(times_file)] if times_file is not None else [d / "times.txt", d.parent / "times.txt"]
    for p in cand:
        if p.exists():
            try:
                t = np.loadtxt(p, ndmin=1)
            except ValueError as exc:
                raise InputFileError(p, f"not a KITTI times file ({exc})") from None
            if t.size < n:
                raise InputFileError(p, f"{t.size} time stamps for {n} scans")
            return t[:n]
        if times_file is not None:
            raise InputFileError(p, "times file not found")
    return None


def iter_pcd(paths: str | Path | list[Path], rate_hz: float = 10.0, t0_ns: int = 0) -> Iterator[PointCloudFrame]:
    """Frames of PCD files (a file, a folder of them, or a list), in name order."""
    if isinstance(paths, (str, Path)):
        p = Path(paths)
        files = sorted(p.glob("*.pcd")) if p.is_dir() else [p]
    else:
        files = [Path(x) for x in paths]
    if not files:
        raise InputFileError(Path(paths) if isinstance(paths, (str, Path)) else Path("."), "no .pcd files")
    o3d = open3d()
    for i, f in enumerate(files):
        if not f.exists():
            raise InputFileError(f, "PCD file not found")
        pc = o3d.io.read_point_cloud(str(f), format="pcd")
        pts = np.asarray(pc.points, dtype=np.float64)
        if len(pts) == 0:
            raise InputFileError(f, "no points could be read (empty or not a PCD file)")
        fields = np.zeros(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
        fields["x"], fields["y"], fields["z"] = pts.T
        yield PointCloudFrame(t0_ns + int(round(i / rate_hz * 1e9)), pts, None, fields)


def iter_frames(source: str | Path, topic: str = "/lidar/points", rate_hz: float = 10.0) -> Iterator[PointCloudFrame]:
    """Frames of any supported source: a ROS1/ROS2 bag, a folder of KITTI .bin or PCD files, a PCD file."""
    p = Path(source)
    if not p.exists():
        raise InputFileError(p, "LiDAR source not found (expected a ROS1/ROS2 bag, a folder of "
                                "KITTI .bin or PCD files, or a .pcd file)")
    if p.is_dir() and any(p.glob("*.bin")):
        return iter_kitti_bins(p, rate_hz=rate_hz)
    if (p.is_dir() and any(p.glob("*.pcd"))) or p.suffix == ".pcd":
        return iter_pcd(p, rate_hz=rate_hz)
    if p.is_dir() and not (p / "metadata.yaml").exists():
        raise InputFileError(p, "folder holds no KITTI .bin or .pcd files and is not a ROS2 bag "
                                "(no metadata.yaml)")
    return iter_pointclouds(p, topic)


__all__ = ["iter_kitti_bins", "iter_pcd", "iter_frames"]
