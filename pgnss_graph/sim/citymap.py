"""The map a user would have: the true lots, displaced, simplified and with wrong heights.

OpenStreetMap-grade building footprints are offset by about a metre, slightly rotated,
sometimes merged with their neighbours or missing, and their heights are off by metres (often
estimated from a storey count). The estimators only ever see this map (``city.geojson``).
"""

from __future__ import annotations

import numpy as np

from ..citymodel.footprints import Footprint
from .scenario import MapErrors
from .terrain import Terrain


def _centroid(xy: np.ndarray) -> np.ndarray:
    return xy.mean(axis=0)


def perturb_map(lots: list[Footprint], cfg: MapErrors, rng: np.random.Generator,
                terrain: Terrain | None = None) -> list[Footprint]:
    """Map footprints from the true lots (podium outlines with the full building height).

    On a non-flat ``terrain`` a map with ``cfg.terrain`` puts each base at the ground under the
    footprint's centroid plus an error (a city model's terrain intersection), else at 0."""
    out: list[Footprint] = []
    used = np.zeros(len(lots), bool)
    centres = np.array([_centroid(f.xy_m) for f in lots]) if lots else np.zeros((0, 2))
    for i, fp in enumerate(lots):
        if used[i]:
            continue
        used[i] = True
        xy, height = fp.xy_m.copy(), fp.height_m
        if rng.random() < cfg.merge_probability:
            # Merge with the nearest unused lot that touches (within 3 m): one bounding box with
            # the area-weighted height, as a mapper tracing a block would do.
            d = np.linalg.norm(centres - centres[i], axis=1)
            d[used] = np.inf
            j = int(np.argmin(d)) if len(d) else -1
            if j >= 0 and np.isfinite(d[j]) and _gap(fp.xy_m, lots[j].xy_m) < 3.0:
                used[j] = True
                both = np.vstack([xy, lots[j].xy_m])
                lo, hi = both.min(axis=0), both.max(axis=0)
                xy = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
                a_i, a_j = fp.area_m2, lots[j].area_m2
                height = (a_i * fp.height_m + a_j * lots[j].height_m) / (a_i + a_j)
        if rng.random() < cfg.drop_probability:
            continue
        c = _centroid(xy)
        ang = np.deg2rad(cfg.rotation_sigma_deg) * rng.standard_normal()
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        shift = cfg.position_sigma_m * rng.standard_normal(2)
        xy = (xy - c) @ rot.T + c + shift
        h = height * (1.0 + cfg.height_scale_sigma * rng.standard_normal()) \
            + cfg.height_sigma_m * rng.standard_normal()
        h = max(3.0, round(h, 1))
        base = 0.0
        if terrain is not None and not terrain.flat and cfg.terrain:
            base = round(float(terrain.height_m(_centroid(xy))) + cfg.base_sigma_m * rng.standard_normal(), 2)
        out.append(Footprint(xy, base, base + h, fp.ident, "building"))
    return out


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Distance between two axis-aligned rectangles given by their corners."""
    alo, ahi = a.min(axis=0), a.max(axis=0)
    blo, bhi = b.min(axis=0), b.max(axis=0)
    d = np.maximum(0.0, np.maximum(blo - ahi, alo - bhi))
    return float(np.hypot(*d))
