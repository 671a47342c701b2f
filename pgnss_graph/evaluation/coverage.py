"""Which evaluation epochs a city model covers: the truth within a radius of a modelled building.

A city model helps only where it has buildings; a real model covers part of a drive (the TST
KML: about 40 % of the epochs within 30 m of a block). Errors are therefore reported inside and
outside the model's coverage. The truth only splits the evaluation; no estimator sees it.
"""

from __future__ import annotations

import numpy as np

from ..frames import EnuFrame
from .metrics import MatchedErrors, interp_truth


def near_buildings(xy_enu_m: np.ndarray, footprints: list, radius_m: float = 30.0) -> np.ndarray:
    """(n,) True where a point (n, 2), ENU metres, lies within ``radius_m`` of a footprint
    (inside one counts as within)."""
    import shapely

    xy = np.asarray(xy_enu_m, float).reshape(-1, 2)
    out = np.zeros(len(xy), bool)
    if not footprints or not len(xy):
        return out
    union = shapely.union_all([shapely.Polygon(f.xy_m) for f in footprints])
    ok = np.isfinite(xy).all(axis=1)
    pts = shapely.points(xy[ok])
    out[ok] = shapely.distance(union, pts) <= radius_m
    return out


def coverage_mask(m: MatchedErrors, truth, frame: EnuFrame, footprints: list, radius_m: float = 30.0,
                  max_gap_s: float = 1.5) -> np.ndarray:
    """(n,) per evaluation epoch of ``m``: the truth there is within ``radius_m`` of a building."""
    p = interp_truth(truth, m.t_gps_s, max_gap_s)
    xy = np.full((len(m.t_gps_s), 2), np.nan)
    ok = np.isfinite(p).all(axis=1)
    if ok.any():
        xy[ok] = frame.to_enu(p[ok])[:, :2]
    return near_buildings(xy, footprints, radius_m)


def split(m: MatchedErrors, mask: np.ndarray) -> tuple[MatchedErrors, MatchedErrors]:
    """(inside, outside) of the evaluation epochs."""
    return (MatchedErrors(m.t_gps_s[mask], m.err_enu_m[mask], m.available[mask]),
            MatchedErrors(m.t_gps_s[~mask], m.err_enu_m[~mask], m.available[~mask]))


__all__ = ["near_buildings", "coverage_mask", "split"]
