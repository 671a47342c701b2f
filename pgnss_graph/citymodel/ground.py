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
        """(m,) ground heights at points (m, 2) (or (m, 3), z ignored); 0 without footprints."""
        q = np.atleast_2d(np.asarray(xy, float))[:, :2]
        if self._tree is None:
            return np.zeros(len(q))
        if self.flat or self.k < 3:
            return np.full(len(q), float(np.median(self.base)))
        d, i = self._tree.query(q, k=self.k)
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
