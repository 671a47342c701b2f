"""Moving vehicles: buses and cars driving along the streets (axis-aligned boxes).

Vehicles keep to left-hand lanes (traffic moving +axis drives on the left of the centre line),
wrap around at the street ends, and never use the rover's own lane on the rover's streets, so
they pass it but do not drive through it. Double-decker buses are tall enough to hide building
walls from the LiDAR and to block satellites low over the street.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .city import StreetGrid
from .scenario import Traffic
from .terrain import Terrain


@dataclass
class MovingVehicles:
    """n vehicles: street axis (0: along x, 1: along y), lateral coordinate, direction, speed."""

    axis: np.ndarray
    lateral_m: np.ndarray
    direction: np.ndarray
    speed_m_s: np.ndarray
    start_m: np.ndarray
    lo_m: np.ndarray
    hi_m: np.ndarray
    size_m: np.ndarray  # (n, 3) length, width, height
    is_bus: np.ndarray
    terrain: Terrain | None = None  # the vehicles stand on it (None: flat)

    def __len__(self) -> int:
        return int(self.axis.size)

    def boxes_at(self, t_s: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned boxes at time(s) t: (lo, hi) of shape (..., n, 3)."""
        t = np.asarray(t_s, float)[..., None]
        span = self.hi_m - self.lo_m
        along = self.lo_m + np.mod(self.start_m - self.lo_m + self.direction * self.speed_m_s * t, span)
        half_len, half_w, h = self.size_m[:, 0] / 2, self.size_m[:, 1] / 2, self.size_m[:, 2]
        cx = np.where(self.axis == 0, along, self.lateral_m)
        cy = np.where(self.axis == 0, self.lateral_m, along)
        hx = np.where(self.axis == 0, half_len, half_w)
        hy = np.where(self.axis == 0, half_w, half_len)
        hx, hy = np.broadcast_to(hx, cx.shape), np.broadcast_to(hy, cy.shape)
        z0 = (self.terrain.height_m(np.stack([cx, cy], axis=-1)) if self.terrain is not None
              and not self.terrain.flat else np.zeros(cx.shape))
        lo = np.stack([cx - hx, cy - hy, z0], axis=-1)
        hi = np.stack([cx + hx, cy + hy, z0 + np.broadcast_to(h, cx.shape)], axis=-1)
        return lo, hi


def make_traffic(cfg: Traffic, grid: StreetGrid | None, rover_lanes: set[tuple[int, float]],
                 rng: np.random.Generator) -> MovingVehicles:
    """Place buses and cars on random streets and lanes.

    ``rover_lanes`` holds (axis, lateral) of lanes the rover uses; vehicles avoid them.
    Vehicles on cross streets still pass through intersections the rover is in (the LiDAR
    then sits inside a box for a moment: :func:`ray_box_hits` ``skip_enclosing``).
    """
    n = cfg.n_buses + cfg.n_cars if grid is not None else 0
    axis, lat, direc, speed, start, lo, hi, size, bus = ([] for _ in range(9))
    if n:
        streets = grid.streets()
        for k in range(n):
            is_bus = k < cfg.n_buses
            for _ in range(50):
                st = streets[int(rng.integers(len(streets)))]
                ax = 0 if st.axis == "x" else 1
                d = 1.0 if rng.random() < 0.5 else -1.0
                # Left-hand traffic: +axis traffic on the left of the centre line.
                left_sign = (1.0 if ax == 0 else -1.0) * d
                lane = 3.0 if (st.width_m < 18.0 or rng.random() < 0.5) else st.width_m / 2 - 3.3
                lateral = st.coord_m + left_sign * lane
                if not any(a == ax and abs(lat_r - lateral) < 2.5 for a, lat_r in rover_lanes):
                    break
            axis.append(ax)
            lat.append(lateral)
            direc.append(d)
            speed.append(rng.uniform(*cfg.speed_m_s))
            start.append(rng.uniform(st.start_m, st.end_m))
            lo.append(st.start_m)
            hi.append(st.end_m)
            size.append(cfg.bus_size_m if is_bus else cfg.car_size_m)
            bus.append(is_bus)
    return MovingVehicles(np.array(axis, int), np.array(lat, float), np.array(direc, float),
                          np.array(speed, float), np.array(start, float), np.array(lo, float),
                          np.array(hi, float), np.array(size, float).reshape(-1, 3),
                          np.array(bus, bool))


def ray_box_hits(origins: np.ndarray, dirs: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 t_max: float | np.ndarray = np.inf, skip_enclosing: bool = False) -> np.ndarray:
    """Nearest hit distance of rays with axis-aligned boxes (slab method), inf where none.

    A ray that starts inside a box hits it at 0 (a signal reflected at a wall point a bus
    covers is blocked by the bus), unless ``skip_enclosing``: then a box holding the ray's origin
    is no obstacle (a LiDAR inside a vehicle's box would return range 0 in every direction).

    Parameters
    ----------
    origins, dirs : (r, 3) rays (dirs unit)
    lo, hi : (b, 3) boxes shared by all rays, or (r, b, 3) boxes per ray (moving boxes seen at
        each ray's own time)
    """
    o = origins[:, None, :]
    d = dirs[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        t1 = (lo - o) * inv
        t2 = (hi - o) * inv
    tmin = np.nanmax(np.minimum(t1, t2), axis=2)
    tmax = np.nanmin(np.maximum(t1, t2), axis=2)
    if skip_enclosing:
        hit = (tmax >= tmin) & (tmin >= 0.0)
        t = np.where(hit, tmin, np.inf)
    else:
        hit = tmax >= np.maximum(tmin, 0.0)
        t = np.where(hit, np.maximum(tmin, 0.0), np.inf)
    t_max = np.asarray(t_max, float)
    t = np.where(t < (t_max[:, None] if t_max.ndim else t_max), t, np.inf)
    return t.min(axis=1) if t.shape[1] else np.full(len(origins), np.inf)
