"""Deterministic RANSAC plane fit for LiDAR points.

Written by hand because Open3D's ``PointCloud.segment_plane`` (0.20) is not reproducible: its
threads race to publish the best model, so when two hypotheses tie on inlier count, which is
common in the small, noisy clusters of a building façade, the winner changes from call to call
even with ``open3d.utility.random.seed`` set (measured: two different planes in 50 calls on one
174-point cluster, and different wall maps and NLOS decisions between identical runs). Here the
hypotheses are drawn from a seeded numpy generator and scored all at once as one matrix product,
the first best wins, and the winner is refined by a least-squares fit to its inliers. Scoring
uses at most ``max_score_points`` evenly strided points so a 20k-point ground fit stays cheap.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..linalg import cross_rows


def ransac_plane(points_m: np.ndarray, distance_m: float, iterations: int = 150, seed: int = 0,
                 max_score_points: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Plane with the most inliers.

    Parameters
    ----------
    points_m : (n, 3) points, any Cartesian frame, metres; n >= 3
    distance_m : inlier distance to the plane, metres
    iterations : number of 3-point hypotheses

    Returns
    -------
    plane : (4,) [a, b, c, d] with a x + b y + c z + d = 0 and unit normal (a, b, c)
    inliers : (k,) indices of the points within ``distance_m`` of the refined plane

    Raises
    ------
    ValueError : fewer than 3 points, or all of them collinear
    """
    p = np.asarray(points_m, float)
    n = len(p)
    if n < 3:
        raise ValueError(f"a plane needs at least 3 points, got {n}")
    tri = p[_draws(n, iterations, seed)]
    normal = cross_rows(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normal, axis=1)
    ok = norm > 1e-9
    if not ok.any():
        raise ValueError("points are collinear: no plane")
    normal = normal[ok] / norm[ok, None]
    d = -np.einsum("ij,ij->i", normal, tri[ok, 0])
    score_pts = p[:: max(1, n // max_score_points)]
    dist = score_pts @ normal.T
    dist += d
    np.abs(dist, out=dist)
    counts = np.count_nonzero(dist < distance_m, axis=0)
    best = int(np.argmax(counts))
    plane = np.append(normal[best], d[best])
    inl = np.nonzero(np.abs(p @ plane[:3] + plane[3]) < distance_m)[0]
    if len(inl) >= 3:  # least-squares refinement on the inliers
        q = p[inl]
        c = q.mean(axis=0)
        nrm = np.linalg.svd(q - c, full_matrices=False)[2][-1]
        plane = np.append(nrm, -nrm @ c)
        inl = np.nonzero(np.abs(p @ plane[:3] + plane[3]) < distance_m)[0]
    return plane, inl


@lru_cache(maxsize=1024)
def _draws(n: int, iterations: int, seed: int) -> np.ndarray:
    """The seeded generator's (iterations, 3) point indices for n points (read-only). Cached:
    they depend on (n, iterations, seed) alone, and making the generator cost a tenth of a small
    cluster's fit (measured on 974 fits of a 64-beam drive: 0.23-0.28 -> 0.21 ms a fit, the
    planes bit for bit the same); 1024 sizes hold the clusters of a street (median 152 points)."""
    out = np.random.default_rng(seed).integers(0, n, size=(iterations, 3))
    out.flags.writeable = False
    return out


__all__ = ["ransac_plane"]
