"""A spinning multi-beam LiDAR in the true world (Open3D ray casting).

Each sweep rotates clockwise (seen from above) once per frame. Every column of beams is fired
at its own time, from the sensor pose at that time, so the vehicle's motion during the sweep
distorts the frame exactly as it does a real one (deskewing matters). Points are expressed in
the LiDAR frame *at their own firing time* (raw sensor output) with fields x, y, z, intensity,
ring (beam index, 0 = lowest) and time (seconds after the frame's stamp, the sweep start).
Moving vehicles are boxes at the firing time of each column.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..citymodel.mesh import RayScene
from .city import (BUILDING, FACADE, FOLIAGE, FURNITURE, GROUND, MOVING_VEHICLE, PARKED_CAR)
from .scenario import Lidar
from .traffic import MovingVehicles, ray_box_hits
from .trajectory import Trajectory

REFLECTIVITY = {GROUND: 18.0, BUILDING: 55.0, FACADE: 140.0, FURNITURE: 90.0, PARKED_CAR: 110.0,
                FOLIAGE: 35.0, MOVING_VEHICLE: 100.0}


@dataclass
class LidarFrame:
    stamp_s: float
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    intensity: np.ndarray
    ring: np.ndarray
    time: np.ndarray
    label: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.x.size)


_REFL_TABLE = np.array([REFLECTIVITY[k] for k in range(len(REFLECTIVITY))])


def _in_window(p: np.ndarray, normals: np.ndarray, cfg: Lidar) -> np.ndarray:
    """Whether facade hit points fall on a window pane (storeys of ``storey_m``, bays of
    ``bay_m``; panes from 0.9 m above each floor to 0.6 m below the next, 0.25 m mullions)."""
    along = np.where(np.abs(normals[:, 0]) > np.abs(normals[:, 1]), p[:, 1], p[:, 0])
    z = p[:, 2] - 0.0
    zs = np.mod(z, cfg.storey_m)
    xs = np.mod(along, cfg.bay_m)
    return (z > 4.0) & (zs > 0.9) & (zs < cfg.storey_m - 0.6) & (xs > 0.25) & (xs < cfg.bay_m - 0.25)


class LidarModel:
    """Beam pattern and mounting of the simulated LiDAR."""

    def __init__(self, cfg: Lidar, R_body_lidar: np.ndarray, t_body_lidar_m: np.ndarray) -> None:
        self.cfg = cfg
        self.R_body_lidar = np.asarray(R_body_lidar, float)
        self.t_body_lidar = np.asarray(t_body_lidar_m, float)
        el = np.deg2rad(np.linspace(cfg.vertical_fov_deg[0], cfg.vertical_fov_deg[1], cfg.n_beams))
        az = -2.0 * np.pi * np.arange(cfg.columns) / cfg.columns
        ce, se = np.cos(el)[:, None], np.sin(el)[:, None]
        self.dirs_lidar = np.stack([ce * np.cos(az)[None, :], ce * np.sin(az)[None, :],
                                    np.broadcast_to(se, (cfg.n_beams, cfg.columns))], axis=-1)
        self.col_offset_s = np.arange(cfg.columns) / (cfg.columns * cfg.rate_hz)

    def scan(self, t_start_s: float, traj: Trajectory, scene: RayScene,
             vehicles: MovingVehicles | None, rng: np.random.Generator) -> LidarFrame:
        """One sweep starting at ``t_start_s`` (seconds since the scenario start)."""
        cfg = self.cfg
        t_col = t_start_s + self.col_offset_s
        m = traj.sample(t_col)
        r_eb = m.R_enu_body()
        r_el = r_eb @ self.R_body_lidar
        origin = m.pos_enu_m + np.einsum("nij,j->ni", r_eb, self.t_body_lidar)
        dirs = np.einsum("cij,bcj->bci", r_el, self.dirs_lidar)  # (beams, cols, 3)
        nb, nc = cfg.n_beams, cfg.columns
        o = np.broadcast_to(origin[None, :, :], (nb, nc, 3)).reshape(-1, 3)
        d = dirs.reshape(-1, 3)
        t_hit, prim, normals = scene.cast(o, d)
        labels = np.where(prim >= 0, scene.mesh.labels[np.maximum(prim, 0)], -1)
        cos_inc = np.abs(np.einsum("ij,ij->i", normals, d))
        if vehicles is not None and len(vehicles):
            lo, hi = vehicles.boxes_at(t_col)  # (cols, n_veh, 3)
            centre = 0.5 * (lo[nc // 2] + hi[nc // 2])
            near = np.linalg.norm(centre[:, :2] - origin[nc // 2, :2], axis=1) < cfg.max_range_m + 15
            if np.any(near):
                col_of_ray = np.tile(np.arange(nc), nb)
                t_veh = ray_box_hits(o, d, lo[col_of_ray][:, near], hi[col_of_ray][:, near],
                                     cfg.max_range_m, skip_enclosing=True)
                closer = t_veh < t_hit
                t_hit = np.where(closer, t_veh, t_hit)
                labels = np.where(closer, MOVING_VEHICLE, labels)
                cos_inc = np.where(closer, 0.8, cos_inc)
        ok = np.isfinite(t_hit) & (t_hit >= cfg.min_range_m) & (t_hit <= cfg.max_range_m)
        # Glazing: beams that hit a window pane of a building facade mostly pass through or
        # reflect away (no return), so facades return a grid of floor slabs and mullions.
        hit = o + np.where(np.isfinite(t_hit), t_hit, 0.0)[:, None] * d
        glass = (labels == BUILDING) & _in_window(hit, normals, cfg) & (rng.random(t_hit.size) > 0.1)
        # Detection: the echo weakens with range, low reflectivity and grazing incidence.
        refl_all = _REFL_TABLE[np.clip(labels, 0, len(_REFL_TABLE) - 1)] / 255.0
        r_max = cfg.max_range_m * np.clip(np.sqrt(refl_all * np.clip(cos_inc, 0.0, 1.0) / 0.2), 0.25, 1.0)
        p_det = 1.0 / (1.0 + np.exp((t_hit - r_max) / 3.0))
        ok &= ~glass & (rng.random(t_hit.size) < np.where(np.isfinite(t_hit), p_det, 0.0))
        r = t_hit[ok] + cfg.range_sigma_m * rng.standard_normal(int(ok.sum()))
        dl = np.broadcast_to(self.dirs_lidar, (nb, nc, 3)).reshape(-1, 3)[ok]
        p = r[:, None] * dl
        lab = labels[ok]
        refl = _REFL_TABLE[lab]  # labels are 0..6 here (a finite hit)
        inten = refl * np.clip(cos_inc[ok], 0.05, 1.0) * (1.0 - 0.4 * r / cfg.max_range_m)
        inten = np.clip(inten + rng.normal(0.0, 2.0, lab.size), 0.0, 255.0)
        ring = np.repeat(np.arange(nb, dtype=np.uint16), nc)[ok]
        tt = np.tile(self.col_offset_s, nb)[ok]
        # Order points by firing time (column), as a driver streams them.
        order = np.argsort(tt, kind="stable")
        return LidarFrame(t_start_s, p[order, 0].astype(np.float32), p[order, 1].astype(np.float32),
                          p[order, 2].astype(np.float32), inten[order].astype(np.float32),
                          ring[order], tt[order].astype(np.float32), lab[order].astype(np.int16))
