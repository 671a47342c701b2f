"""Receiver-satellite geometry: ranges with the Sagnac term, line-of-sight vectors.

Satellite positions are ECEF at transmit time; the Earth rotates during the signal's flight, and
the range in the ECEF frame of reception is ``|r_s - r_r| + omega_e (x_s y_r - y_s x_r) / c``
(IS-GPS-200 20.3.3.4.3.2, first order; RTKLIB's ``geodist``).
"""

from __future__ import annotations

import numpy as np

from .constants import C_M_S, OMEGA_E_GPS_RAD_S


def sagnac_m(sat_ecef_m: np.ndarray, rx_ecef_m: np.ndarray) -> np.ndarray:
    """Sagnac correction (n,) metres for satellites (n, 3) and receivers (n, 3) or (3,)."""
    s = np.asarray(sat_ecef_m, float)
    r = np.broadcast_to(np.asarray(rx_ecef_m, float), s.shape)
    return OMEGA_E_GPS_RAD_S * (s[..., 0] * r[..., 1] - s[..., 1] * r[..., 0]) / C_M_S


def geometric_range_m(sat_ecef_m: np.ndarray, rx_ecef_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range with Sagnac term and unit line-of-sight vectors (receiver -> satellite).

    Returns
    -------
    range_m : (n,) metres
    los : (n, 3) unit vectors in ECEF
    """
    s = np.asarray(sat_ecef_m, float)
    r = np.broadcast_to(np.asarray(rx_ecef_m, float), s.shape)
    d = s - r
    dist = np.linalg.norm(d, axis=-1)
    return dist + sagnac_m(s, r), d / dist[..., None]


def range_gradient(sat_ecef_m: np.ndarray, los: np.ndarray) -> np.ndarray:
    """d(range incl. Sagnac)/d(receiver ECEF position), (n, 3), from the unit LOS vectors."""
    s = np.atleast_2d(np.asarray(sat_ecef_m, float))
    sag = (OMEGA_E_GPS_RAD_S / C_M_S) * np.column_stack([-s[:, 1], s[:, 0], np.zeros(len(s))])
    return -np.atleast_2d(los) + sag
