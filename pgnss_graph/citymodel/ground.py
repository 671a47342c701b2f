"""The ground a city model's buildings stand on, as a smooth surface.

A city model that carries terrain (CityGML and KML with absolute bases, the simulator's map)
gives each footprint the ground height at its terrain intersection; an OSM-like one gives every
base 0. At any point the ground is a local surface fitted by weighted least squares to the bases of the
``k`` nearest footprints (at their centroids; weights fall off beyond ``scale_m``; a quadric
with ten or more), so sloping
streets come out sloping and a model without terrain comes out exactly as flat as it says.
Hand-written (a few lines of batched normal equations) because no interpolator of scipy fits a
local plane with extrapolation into the streets between the footprints.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .footprints import Footprint


class GroundModel:
    """Ground height (ENU metres) from footprint bases.

    Parameters
    ----------
    footprints : the city model (ENU)
    k : footprints each local plane is fitted to
    scale_m : distance at which a footprint's weight has halved
    """

    def __init__(self, footprints: list[Footprint], k: int = 20, scale_m: float = 60.0) -> None:
        self.centre = np.array([f.xy_m.mean(axis=0) for f in footprints]) if footprints else np.zeros((0, 2))
        self.base = np.array([f.base_m for f in footprints], float) if footprints else np.zeros(0)
        self.k = int(min(k, len(self.base)))
        self.scale_m = scale_m
        self._tree = cKDTree(self.centre) if len(self.base) else None
        self.flat = bool(len(self.base) == 0 or np.ptp(self.base) == 0.0)

    def height_m(self, xy: np.ndarray) -> np.ndarray:
        """(m,) ground heights at points (m, 2) (or (m, 3), z ignored); 0 without footprints.

        A point farther than ``REACH`` x ``scale_m`` from every footprint gets the weighted mean
        of its neighbours' bases (no surface is known there; a local quadric extrapolated that
        far is meaningless, and its normal equations stop being solvable: a scan placed 8,900 km
        away by a diverged ICP made them singular). A non-finite point gets NaN.
        """
        q = np.atleast_2d(np.asarray(xy, float))[:, :2]
        if self._tree is None:
            return np.zeros(len(q))
        if self.flat or self.k < 3:
            return np.full(len(q), float(np.median(self.base)))
        out = np.full(len(q), np.nan)
        fin = np.isfinite(q).all(axis=1)
        d, i = self._tree.query(q[fin], k=self.k)
        near = d[:, 0] <= REACH * self.scale_m
        h = np.full(len(d), float(np.median(self.base)))  # beyond floating point's reach (d = inf)
        far = ~near & np.isfinite(d).all(axis=1)
        if far.any():
            # weights relative to the nearest neighbour's: they do not underflow however far
            df, i_f = d[far], i[far]
            w = (1.0 + (df[:, :1] / self.scale_m) ** 2) / (1.0 + (df / self.scale_m) ** 2)
            h[far] = (w * self.base[i_f]).sum(axis=1) / w.sum(axis=1)
        if near.any():
            h[near] = self._local_fit(q[fin][near], d[near], i[near])
        out[fin] = h
        return out

    def _local_fit(self, q: np.ndarray, d: np.ndarray, i: np.ndarray) -> np.ndarray:
        """The local weighted least-squares surface's height at each point (its constant term)."""
        w = 1.0 / (1.0 + (d / self.scale_m) ** 2)
        dx = (self.centre[i] - q[:, None, :]) / self.scale_m  # (m, k, 2), origin at the query point
        cols = [np.ones(i.shape), dx[..., 0], dx[..., 1]]
        if self.k >= 10:  # a local quadric: streets curve over the hundred metres a fit spans
            cols += [dx[..., 0] ** 2, dx[..., 0] * dx[..., 1], dx[..., 1] ** 2]
        A = np.stack(cols, axis=2)  # (m, k, p)
        AtW = A.transpose(0, 2, 1) * w[:, None, :]
        N = AtW @ A
        # A small ridge on all but the height keeps collinear neighbours (one row of buildings)
        # solvable and lets few neighbours fall back to a plane.
        ridge = 1e-5 * w.sum(axis=1)
        for j in range(1, A.shape[2]):
            N[:, j, j] += ridge
        rhs = AtW @ self.base[i][:, :, None]
        return np.linalg.solve(N, rhs)[:, 0, 0]


#: beyond this many ``scale_m`` from the nearest footprint the ground is the neighbours' mean base
REACH = 5.0
