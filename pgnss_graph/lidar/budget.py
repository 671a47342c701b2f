"""A per-frame point budget: thin a dense LiDAR's frame to what the front end holds at 10 Hz.

The front end's cost (KISS-ICP, its point-to-plane information, wall detection, the scan the
city-model match uses) grows with the points of a frame. Its defaults were chosen on a 32-beam,
1024-column sensor; a 64- or 128-beam sensor gives two or four times the points for the same
walls. The rule (``thin_frame``):

- a frame with at most ``max_points`` returns is kept whole;
- a denser one keeps every k-th *column* (azimuth step), k = ceil(n / max_points). Every beam is
  kept, so the vertical resolution that sees wall tops is the sensor's own; what remains is the
  frame the same sensor gives in a lower horizontal-resolution mode (as Ouster's 2048 / 1024 /
  512 modes). Columns are azimuth bins of the sensor's own step, estimated from the frame as
  2 pi n_beams / n_returns when it has a ``ring`` field (n_beams: its rings);
- without a ring field, every k-th return in the frame's order (a spinning sensor's driver
  writes a column or a ring at a time; either way the thinning is uniform in azimuth).

Two stages also cap the *lines* they work on, since their cost and output grow with the lines
rather than the points: the wall detection (``SegmentationConfig.max_lines``) and the feature
selection (``FeatureSettings.max_lines``) take every k-th line of a sensor with more than
``max_lines`` (32, the sensor their defaults were chosen on), k = floor(lines / max_lines): the
most thinning that leaves at least ``max_lines`` lines (``line_stride``, ``every_kth_line``; a
floor, so a 64-beam sweep that starts mid-line and shows 65 runs is still thinned by 2). A
64-beam frame within the point budget (every second column) then gives the wall detection every
second line of those columns: walls and their top edges are still seen at 1.4 deg vertical
spacing (as a 32-beam sensor over the same field sees them), from a quarter of the sensor's
points. The odometry and the match's scan keep every line.

A thinned frame's kept columns are k bins apart, and far from the sensor that gap is wider than
KISS-ICP's map voxels: a 128-beam, 1024-column sensor keeps every 3rd of its ~730 bins (sky
returns lost), 1.5 deg, 1.5 m apart at 58 m. As the vehicle turns, each frame samples a far
facade in other strips than the map holds, so its far points' nearest map points lie up to half
a gap beside them. The odometry registers such a frame only out to the range where the gap is
one voxel (``OdometrySettings.thinned_gap_voxels``; ``kept_column_gap_rad``): a 128-beam frame
out to ~58 m, a 64-beam one (every 2nd of ~900 bins) out to ~107 m, so within its 100 m range.
The deskewed frame it returns, which the walls, the features and the match see, keeps the
whole range.

The budget counts a frame's returns as they come, before the odometry's range limits
(``OdometrySettings.min_range_m`` / ``max_range_m``). Written here because neither KISS-ICP nor
Open3D thins by sensor column (their voxel filters do not bound the count).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..datasets.rosbag_source import PointCloudFrame

#: a 32-beam, 1024-column frame: the sensor the front end's defaults were chosen on
DEFAULT_MAX_POINTS = 32 * 1024


def column_stride(n_points: int, max_points: int | None) -> int:
    """k of the module docstring (1: keep the frame whole)."""
    if max_points is None or max_points <= 0 or n_points <= max_points:
        return 1
    return int(np.ceil(n_points / max_points))


def thin_indices(points: np.ndarray, ring: np.ndarray | None, max_points: int | None) -> np.ndarray | None:
    """Indices of the returns kept (None: all of them). ``points`` (n, 3) in the sensor frame."""
    n = len(points)
    k = column_stride(n, max_points)
    if k == 1:
        return None
    if ring is None:
        return np.arange(0, n, k)
    n_beams = max(int(np.unique(ring).size), 1)
    cols = max(n // n_beams, 1)
    az = np.arctan2(points[:, 1], points[:, 0])
    col = np.floor((az + np.pi) / (2 * np.pi) * cols).astype(np.int64)
    keep = np.nonzero(col % k == 0)[0]
    return keep


def kept_column_gap_rad(points: np.ndarray, ring: np.ndarray | None, max_points: int | None) -> float | None:
    """Azimuth (rad) between the columns ``thin_indices`` keeps: k column bins of 2 pi n_beams /
    n_returns each (None: the frame is kept whole, or has no ring field to tell its columns)."""
    n = len(points)
    k = column_stride(n, max_points)
    if k == 1 or ring is None:
        return None
    n_beams = max(int(np.unique(ring).size), 1)
    return float(k * 2 * np.pi / max(n // n_beams, 1))


def line_stride(n_lines: int, max_lines: int | None) -> int:
    """k of the line caps (module docstring): lines whose number is a multiple of k are used
    (1: every line)."""
    if max_lines is None or max_lines <= 0:
        return 1
    return max(1, n_lines // max_lines)


def every_kth_line(ring: np.ndarray | None, max_lines: int | None) -> np.ndarray | None:
    """(n,) bool mask of the returns on the lines kept (None: all of them) for the ring (beam)
    number of each return."""
    if ring is None or max_lines is None:
        return None
    r = np.asarray(ring).astype(np.int64, copy=False)
    k = line_stride(int(np.unique(r).size), max_lines)
    if k == 1:
        return None
    return r % k == 0


def frame_ring(fr: PointCloudFrame) -> np.ndarray | None:
    """(n,) the scan line of each return of a frame, from its ``ring`` field (None: no such field,
    or its fields are not per return)."""
    names = fr.fields.dtype.names or ()
    return np.asarray(fr.fields["ring"]) if "ring" in names and len(fr.fields) == len(fr.points) else None


def thin_frame(fr: PointCloudFrame, max_points: int | None) -> PointCloudFrame:
    """The frame within the budget (the same object when it already is)."""
    ring = frame_ring(fr)
    idx = thin_indices(np.asarray(fr.points, float), ring, max_points)
    if idx is None:
        return fr
    return dataclasses.replace(fr, points=fr.points[idx], time_s=None if fr.time_s is None else fr.time_s[idx],
                               fields=fr.fields[idx] if len(fr.fields) == len(fr.points) else fr.fields)
