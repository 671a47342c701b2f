"""Top edges of buildings (TEBs) in the skyplot (Wen et al. eq. 3) and the LOS/NLOS decision.

For a wall whose top edge is the horizontal segment E-F at height H, seen from the antenna A,
the edge's elevation at azimuth phi is exact in closed form: with the wall at perpendicular
horizontal distance alpha from A and its foot point at azimuth phi_n,
r(phi) = alpha / cos(phi - phi_n) and el(phi) = atan2(H - A_z, r(phi)), for phi between the
azimuths of E and F. A satellite is NLOS when its elevation is below the highest TEB at its
azimuth (minus a margin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..citymodel.mesh import Walls


@dataclass
class TopEdges:
    """TEBs seen from one antenna position: per wall, azimuths of E and F (rad, from north,
    clockwise), the foot azimuth and perpendicular distance, and the edge height above A."""

    az_e: np.ndarray
    az_f: np.ndarray
    az_n: np.ndarray
    alpha_m: np.ndarray
    dh_m: np.ndarray

    def __len__(self) -> int:
        return int(self.az_e.size)

    def elevation_at(self, az_rad: np.ndarray) -> np.ndarray:
        """Highest TEB elevation (rad) at each azimuth; -pi/2 where no wall spans it. (n,)"""
        az = np.atleast_1d(np.asarray(az_rad, float))
        out = np.full(az.size, -np.pi / 2)
        for i in range(len(self)):
            span = np.mod(self.az_f[i] - self.az_e[i], 2 * np.pi)
            rel = np.mod(az - self.az_e[i], 2 * np.pi)
            inside = rel <= span
            if not np.any(inside):
                continue
            c = np.cos(az[inside] - self.az_n[i])
            r = self.alpha_m[i] / np.maximum(c, 1e-6)
            out[inside] = np.maximum(out[inside], np.arctan2(self.dh_m[i], r))
        return out

    def polyline(self, i: int, n: int = 30) -> tuple[np.ndarray, np.ndarray]:
        """Points (az, el) along TEB i, for plots."""
        span = np.mod(self.az_f[i] - self.az_e[i], 2 * np.pi)
        az = self.az_e[i] + np.linspace(0.0, span, n)
        r = self.alpha_m[i] / np.maximum(np.cos(az - self.az_n[i]), 1e-6)
        return np.mod(az, 2 * np.pi), np.arctan2(self.dh_m[i], r)


def _azimuth(v: np.ndarray) -> np.ndarray:
    return np.mod(np.arctan2(v[..., 0], v[..., 1]), 2 * np.pi)


def top_edges(walls: Walls, antenna_enu_m: np.ndarray) -> TopEdges:
    """TEBs of walls (with their extended heights ``walls.z1``) from an antenna position."""
    a = np.asarray(antenna_enu_m, float)
    if len(walls) == 0:
        z = np.zeros(0)
        return TopEdges(z, z, z, z, z)
    e = walls.p0 - a[:2]
    f = walls.p1 - a[:2]
    az_e, az_f = _azimuth(e), _azimuth(f)
    # Order E -> F clockwise (increasing azimuth) as seen from A.
    swap = np.mod(az_f - az_e, 2 * np.pi) > np.pi
    az_e, az_f = np.where(swap, az_f, az_e), np.where(swap, az_e, az_f)
    n = walls.normal[:, :2]
    en = np.einsum("ij,ij->i", e, n)
    alpha = np.abs(en)
    foot = n * en[:, None]  # from A to the wall plane, perpendicular
    az_n = _azimuth(foot)
    return TopEdges(az_e, az_f, az_n, alpha, walls.z1 - a[2])


def nlos_flags(edges: TopEdges, sat_az_rad: np.ndarray, sat_el_rad: np.ndarray,
               margin_deg: float = 0.0) -> np.ndarray:
    """(n,) True where the satellite is below a TEB (NLOS)."""
    return np.asarray(sat_el_rad) < edges.elevation_at(sat_az_rad) - np.deg2rad(margin_deg)


@dataclass
class SkyView:
    """What a skyplot shows: top edges and each satellite's (az, el) and decision. The
    navigator's per-epoch decisions (``navigation.nlos.EpochDecisions``) have the same fields."""

    edges: TopEdges
    sat: np.ndarray
    az_rad: np.ndarray
    el_rad: np.ndarray
    action: np.ndarray
