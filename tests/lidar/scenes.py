"""Explicitly constructed LiDAR scans: rays of a spinning multi-beam sensor cast analytically
against planes, so every point's surface (and every crease) is known exactly.

The sensor sits at the origin of its frame, ``height`` above a flat ground (z = -height). The
scene is a set of finite rectangles; each ray returns the nearest hit (or nothing). Points are
stored ring by ring with increasing azimuth from -pi, as KITTI stores them, with a ``ring``
index per point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Plane:
    """Points x with n . x = offset, limited to lo <= x <= hi (per axis) — an axis-aligned
    rectangle when n is a coordinate axis."""

    normal: np.ndarray
    offset: float
    lo: np.ndarray
    hi: np.ndarray


@dataclass
class Scan:
    points: np.ndarray  # (n, 3)
    ring: np.ndarray  # (n,)
    plane: np.ndarray  # (n,) index of the plane each point lies on


def corner_scene(height: float = 1.8, x_wall: float = 8.0, y_wall: float = 6.0,
                 wall_top: float = 20.0, ground: bool = True) -> list[Plane]:
    """Ground z = -height, a wall x = x_wall (y <= y_wall) and a wall y = y_wall (x <= x_wall).

    The walls meet in a vertical concave edge at (x_wall, y_wall); each meets the ground in a
    horizontal crease. With ``ground=False`` only the walls.
    """
    big = 1e3
    z0, z1 = -height, wall_top - height
    planes = []
    if ground:
        planes.append(Plane(np.array([0.0, 0.0, 1.0]), -height, np.array([-big, -big, -big]),
                            np.array([big, big, big])))
    planes.append(Plane(np.array([1.0, 0.0, 0.0]), x_wall, np.array([-big, -big, z0]),
                        np.array([big, y_wall, z1])))
    planes.append(Plane(np.array([0.0, 1.0, 0.0]), y_wall, np.array([-big, -big, z0]),
                        np.array([x_wall, big, z1])))
    return planes


def corner_edges(height: float = 1.8, x_wall: float = 8.0, y_wall: float = 6.0):
    """The constructed edges of :func:`corner_scene` as (point, unit direction) lines."""
    return [(np.array([x_wall, y_wall, 0.0]), np.array([0.0, 0.0, 1.0])),  # wall-wall corner
            (np.array([x_wall, 0.0, -height]), np.array([0.0, 1.0, 0.0])),  # wall x, ground
            (np.array([0.0, y_wall, -height]), np.array([1.0, 0.0, 0.0]))]  # wall y, ground


def cast(planes: list[Plane], n_rings: int = 32, n_cols: int = 1800, el_min_deg: float = -24.0,
         el_max_deg: float = 6.0, max_range: float = 100.0, noise_m: float = 0.0,
         seed: int = 0) -> Scan:
    """Cast the rays of an ``n_rings`` x ``n_cols`` spinning sensor against ``planes``."""
    el = np.radians(np.linspace(el_min_deg, el_max_deg, n_rings))
    az = -np.pi + (np.arange(n_cols) + 0.5) * 2 * np.pi / n_cols
    E, A = np.meshgrid(el, az, indexing="ij")  # ring-major
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)
    ring = np.repeat(np.arange(n_rings), n_cols)
    t_best = np.full(len(d), np.inf)
    which = np.full(len(d), -1)
    for k, pl in enumerate(planes):
        dn = d @ pl.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = pl.offset / dn
        hit = (dn != 0) & (t > 0)
        x = d * np.where(hit, t, 0.0)[:, None]
        hit &= np.all((x >= pl.lo - 1e-9) & (x <= pl.hi + 1e-9), axis=1)
        better = hit & (t < t_best)
        t_best[better], which[better] = t[better], k
    ok = np.isfinite(t_best) & (t_best <= max_range)
    if noise_m:
        t_best = t_best + np.random.default_rng(seed).normal(0.0, noise_m, t_best.shape)
    pts = d[ok] * t_best[ok, None]
    return Scan(pts, ring[ok], which[ok])


def rotation(axis, angle_rad: float) -> np.ndarray:
    """Rotation matrix about ``axis`` by ``angle_rad`` (Rodrigues, written out)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1 - np.cos(angle_rad)) * K @ K
