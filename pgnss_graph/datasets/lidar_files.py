"""LiDAR frames from files: KITTI ``.bin`` folders, PCD files, and (dispatching) ROS bags.

Every source yields :class:`~pgnss_graph.datasets.rosbag_source.PointCloudFrame` (stamp in UTC
Unix nanoseconds, sensor-frame points, per-point times when the format has them), so odometry
and scan matching do not care where the frames came from.

- KITTI velodyne: float32 (x, y, z, reflectance) records. Stamps from a ``times.txt`` (seconds
  from the sequence start, one line per scan, as KITTI ships it) when given or found next to
  the folder, else from the scan index and ``rate_hz``. KITTI scans carry no per-point time.
- PCD: read by Open3D (any field layout; x, y, z are used); the header's point count is checked
  against the data first (Open3D pads a truncated ASCII file with zeros); stamps from a times
  file or the order of the files and ``rate_hz``.
- Bags: ROS1 or ROS2 through ``rosbags`` (:func:`iter_pointclouds`).

Files carry no absolute time: a folder's stamps are seconds from its first frame, placed in
time by ``t0_ns`` (the first frame's UTC time) or by a times file of absolute UTC Unix seconds.
:func:`frame_span` says whether a source's stamps are absolute, so that a data set can refuse a
folder it cannot line up with the GNSS (``pipeline.dataset``).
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
            return read_times(p, n)
        if times_file is not None:
            raise InputFileError(p, "times file not found")
    return None


#: stamps above this are UTC Unix seconds (2001 on); below, seconds from the first frame
ABSOLUTE_AFTER_S = 1e9


def read_times(path: str | Path, n: int) -> np.ndarray:
    """(n,) frame stamps of a times file (one number per line, seconds: UTC Unix, or from the
    sequence start); they must be finite and increase."""
    p = Path(path)
    try:
        t = np.loadtxt(p, ndmin=1, usecols=0)
    except (ValueError, IndexError) as exc:
        raise InputFileError(p, f"not a times file: one stamp in seconds per line ({exc})") from None
    if t.size < n:
        raise InputFileError(p, f"{t.size} time stamps for {n} frames")
    t = t[:n]
    if not np.isfinite(t).all():
        raise InputFileError(p, f"line {int(np.nonzero(~np.isfinite(t))[0][0]) + 1}: stamp is not a number")
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        raise InputFileError(p, f"line {bad[0] + 2}: stamp {t[bad[0] + 1]} does not come after {t[bad[0]]}")
    return t


def pcd_points_problem(path: Path) -> str | None:
    """Why the PCD file's data hold fewer points than its header says (None when they do not)."""
    with open(path, "rb") as f:
        head, n_points, data, size = [], None, None, 0
        for _ in range(64):
            line = f.readline()
            if not line:
                break
            words = line.decode("ascii", "replace").split()
            if not words or words[0].startswith("#"):
                continue
            key = words[0].upper()
            head.append(words)
            if key == "POINTS":
                n_points = int(words[1])
            elif key == "DATA":
                data = words[1].lower() if len(words) > 1 else ""
                break
        if n_points is None or data is None:
            return "no points could be read: no POINTS/DATA header (not a PCD file)"
        sizes = next((w[1:] for w in head if w[0].upper() == "SIZE"), [])
        counts = next((w[1:] for w in head if w[0].upper() == "COUNT"), ["1"] * len(sizes))
        rest = f.read()
    if data == "ascii":
        lines = [ln for ln in rest.splitlines() if ln.strip()]
        n_fields = len(sizes) and sum(int(c) for c in counts)
        full = sum(1 for ln in lines if len(ln.split()) >= n_fields)
        if full < n_points:
            return f"truncated: the header says {n_points} points, the data hold {full} complete ones"
    elif data == "binary":
        size = sum(int(a) * int(b) for a, b in zip(sizes, counts))
        if size and len(rest) < n_points * size:
            return (f"truncated: the header says {n_points} points of {size} bytes, the data hold "
                    f"{len(rest) // size}")
    return None


def _pcd_files(paths: str | Path | list[Path]) -> list[Path]:
    if isinstance(paths, (str, Path)):
        p = Path(paths)
        files = sorted(p.glob("*.pcd")) if p.is_dir() else [p]
    else:
        files = [Path(x) for x in paths]
    if not files:
        raise InputFileError(Path(paths) if isinstance(paths, (str, Path)) else Path("."), "no .pcd files")
    return files


def iter_pcd(paths: str | Path | list[Path], rate_hz: float = 10.0, t0_ns: int = 0,
             times_file: str | Path | None = None) -> Iterator[PointCloudFrame]:
    """Frames of PCD files (a file, a folder of them, or a list), in name order; stamps from
    ``times_file`` (one per file) when given, else the file index and ``rate_hz``, from ``t0_ns``."""
    files = _pcd_files(paths)
    times = read_times(times_file, len(files)) if times_file is not None else None
    o3d = open3d()
    for i, f in enumerate(files):
        if not f.exists():
            raise InputFileError(f, "PCD file not found")
        why = pcd_points_problem(f)
        if why:
            raise InputFileError(f, why)
        pc = o3d.io.read_point_cloud(str(f), format="pcd")
        pts = np.asarray(pc.points, dtype=np.float64)
        if len(pts) == 0:
            raise InputFileError(f, "no points could be read (empty or not a PCD file)")
        fields = np.zeros(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
        fields["x"], fields["y"], fields["z"] = pts.T
        t_s = times[i] if times is not None else i / rate_hz
        yield PointCloudFrame(t0_ns + int(round(t_s * 1e9)), pts, None, fields)


def _kind(p: Path) -> str:
    if not p.exists():
        raise InputFileError(p, "LiDAR source not found (expected a ROS1/ROS2 bag, a folder of "
                                "KITTI .bin or PCD files, or a .pcd file)")
    if p.is_dir() and any(p.glob("*.bin")):
        return "kitti"
    if (p.is_dir() and any(p.glob("*.pcd"))) or p.suffix == ".pcd":
        return "pcd"
    if p.is_dir() and not (p / "metadata.yaml").exists():
        raise InputFileError(p, "folder holds no KITTI .bin or .pcd files and is not a ROS2 bag "
                                "(no metadata.yaml)")
    return "bag"


def iter_frames(source: str | Path, topic: str = "/lidar/points", rate_hz: float = 10.0,
                times_file: str | Path | None = None, t0_ns: int = 0) -> Iterator[PointCloudFrame]:
    """Frames of any supported source: a ROS1/ROS2 bag, a folder of KITTI .bin or PCD files, a
    PCD file. For files: stamps from ``times_file`` or ``rate_hz``, from ``t0_ns`` (UTC ns)."""
    p = Path(source)
    kind = _kind(p)
    if kind == "kitti":
        return iter_kitti_bins(p, times_file=times_file, rate_hz=rate_hz, t0_ns=t0_ns)
    if kind == "pcd":
        return iter_pcd(p, rate_hz=rate_hz, t0_ns=t0_ns, times_file=times_file)
    return iter_pointclouds(p, topic)


def frame_span(source: str | Path, rate_hz: float = 10.0, times_file: str | Path | None = None,
               t0_ns: int | None = None) -> tuple[int, int, bool]:
    """(first, last, absolute): the UTC Unix ns of a source's first and last frame without
    reading a point, and whether they are absolute times (a bag's stamps, a times file of UTC
    Unix seconds, a folder given its start time) rather than seconds from the first frame."""
    p = Path(source)
    kind = _kind(p)
    if kind == "bag":
        from .rosbag_source import _open

        reader = _open(p)
        try:
            return int(reader.start_time), int(reader.end_time), True
        finally:
            reader.close()
    files = sorted(p.glob("*.bin")) if kind == "kitti" else _pcd_files(p)
    n = len(files)
    if times_file is None and kind == "kitti":
        cand = [c for c in (p / "times.txt", p.parent / "times.txt") if c.exists()]
        times_file = cand[0] if cand else None
    t = read_times(times_file, n) if times_file is not None else np.arange(n) / rate_hz
    absolute = t0_ns is not None or bool(t[0] > ABSOLUTE_AFTER_S)
    t0 = t0_ns or 0
    return t0 + int(round(t[0] * 1e9)), t0 + int(round(t[-1] * 1e9)), absolute


__all__ = ["iter_kitti_bins", "iter_pcd", "iter_frames", "frame_span", "read_times", "pcd_points_problem"]
