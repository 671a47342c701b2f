"""Frame conversions: WGS-84 ECEF, geodetic and local ENU. The one module that owns them.

Conventions
-----------
- ECEF: WGS-84 Earth-centred, Earth-fixed, metres.
- Geodetic: latitude/longitude in radians internally (``*_rad``), degrees only at interfaces
  (``*_deg``); ellipsoidal height in metres.
- ENU: east-north-up tangent frame anchored at a fixed origin. ``R_enu_ecef`` rotates ECEF
  vectors into ENU: ``v_enu = R_enu_ecef @ v_ecef``.

Geodetic <-> ECEF is delegated to ``pymap3d`` (vectorised, well tested); the ENU rotation is a
3x3 matrix built here because every caller needs the matrix itself (Jacobians, covariances).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

WGS84 = pymap3d.Ellipsoid.from_name("wgs84")

#: ellipsoidal heights a ground receiver (or a city model's origin) can have: the Dead Sea shore
#: to above the highest mountain; anything else in a configuration or a ground truth is a typo
HEIGHT_RANGE_M = (-500.0, 9000.0)


def geodetic_problem(lat_deg: float, lon_deg: float, height_m: float | None = None) -> str | None:
    """Why a latitude / longitude (degrees) / height (m) cannot be a place on the ground, or None."""
    if not (np.isfinite(lat_deg) and -90.0 <= lat_deg <= 90.0):
        return f"latitude {lat_deg:g} deg is outside -90..90"
    if not (np.isfinite(lon_deg) and -180.0 <= lon_deg <= 180.0):
        return f"longitude {lon_deg:g} deg is outside -180..180"
    lo, hi = HEIGHT_RANGE_M
    if height_m is not None and not (np.isfinite(height_m) and lo <= height_m <= hi):
        return f"height {height_m:g} m is outside {lo:g}..{hi:g} m"
    return None


def geodetic_to_ecef(lat_rad: np.ndarray | float, lon_rad: np.ndarray | float,
                     height_m: np.ndarray | float) -> np.ndarray:
    """Geodetic (rad, rad, m) -> ECEF. Returns shape (..., 3), metres."""
    x, y, z = pymap3d.geodetic2ecef(lat_rad, lon_rad, height_m, ell=WGS84, deg=False)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1).astype(float)


def ecef_to_geodetic(xyz_ecef_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF (..., 3) metres -> (lat_rad, lon_rad, height_m), each of shape (...)."""
    xyz = np.asarray(xyz_ecef_m, dtype=float)
    lat, lon, h = pymap3d.ecef2geodetic(xyz[..., 0], xyz[..., 1], xyz[..., 2], ell=WGS84, deg=False)
    shape = xyz.shape[:-1]  # pymap3d squeezes length-1 inputs
    return (np.asarray(lat, float).reshape(shape), np.asarray(lon, float).reshape(shape),
            np.asarray(h, float).reshape(shape))


def rotation_enu_from_ecef(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Rotation matrix R_enu_ecef (3, 3) at the given geodetic latitude/longitude."""
    sl, cl = np.sin(lat_rad), np.cos(lat_rad)
    so, co = np.sin(lon_rad), np.cos(lon_rad)
    return np.array([
        [-so, co, 0.0],
        [-sl * co, -sl * so, cl],
        [cl * co, cl * so, sl],
    ])


@dataclass(frozen=True)
class EnuFrame:
    """A local ENU frame anchored at ``origin_ecef_m``.

    Attributes
    ----------
    origin_ecef_m : (3,) ECEF origin, metres
    R_enu_ecef : (3, 3) rotation taking ECEF vectors to ENU
    """

    origin_ecef_m: np.ndarray
    R_enu_ecef: np.ndarray

    @classmethod
    def at(cls, origin_ecef_m: np.ndarray) -> "EnuFrame":
        origin = np.asarray(origin_ecef_m, dtype=float).reshape(3)
        lat, lon, _ = ecef_to_geodetic(origin)
        return cls(origin, rotation_enu_from_ecef(float(lat), float(lon)))

    @classmethod
    def at_geodetic(cls, lat_rad: float, lon_rad: float, height_m: float) -> "EnuFrame":
        origin = geodetic_to_ecef(lat_rad, lon_rad, height_m)
        return cls(origin, rotation_enu_from_ecef(lat_rad, lon_rad))

    def to_enu(self, xyz_ecef_m: np.ndarray) -> np.ndarray:
        """ECEF points (..., 3) -> ENU points (..., 3), metres."""
        return (np.asarray(xyz_ecef_m, float) - self.origin_ecef_m) @ self.R_enu_ecef.T

    def to_ecef(self, xyz_enu_m: np.ndarray) -> np.ndarray:
        """ENU points (..., 3) -> ECEF points (..., 3), metres."""
        return np.asarray(xyz_enu_m, float) @ self.R_enu_ecef + self.origin_ecef_m


def _local_enu(d_ecef: np.ndarray, at_ecef: np.ndarray) -> np.ndarray:
    """ECEF vectors (n, 3) expressed in the ENU frame at each point of ``at_ecef`` (n, 3)."""
    lat, lon, _ = ecef_to_geodetic(at_ecef)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    e = -so * d_ecef[:, 0] + co * d_ecef[:, 1]
    n = -sl * co * d_ecef[:, 0] - sl * so * d_ecef[:, 1] + cl * d_ecef[:, 2]
    u = cl * co * d_ecef[:, 0] + cl * so * d_ecef[:, 1] + sl * d_ecef[:, 2]
    return np.stack([e, n, u], axis=1)


def enu_errors(est_ecef_m: np.ndarray, ref_ecef_m: np.ndarray) -> np.ndarray:
    """Errors est - ref in the ENU frame of each reference point. Shapes (n, 3) -> (n, 3)."""
    est = np.atleast_2d(np.asarray(est_ecef_m, float))
    ref = np.atleast_2d(np.asarray(ref_ecef_m, float))
    return _local_enu(est - ref, ref)


def azimuth_elevation(rx_ecef_m: np.ndarray, sat_ecef_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (from north, clockwise) and elevation of satellites seen from receivers.

    Parameters
    ----------
    rx_ecef_m : (n, 3) or (3,) receiver ECEF positions, metres
    sat_ecef_m : (n, 3) satellite ECEF positions, metres

    Returns
    -------
    az_rad, el_rad : (n,) radians, azimuth in [0, 2*pi)
    """
    sat = np.atleast_2d(np.asarray(sat_ecef_m, float))
    rx = np.broadcast_to(np.asarray(rx_ecef_m, float), sat.shape)
    e, n, u = _local_enu(sat - rx, rx).T
    az = np.mod(np.arctan2(e, n), 2.0 * np.pi)
    el = np.arctan2(u, np.hypot(e, n))
    return az, el
