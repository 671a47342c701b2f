"""Broadcast ionosphere (Klobuchar) and Saastamoinen troposphere delays, vectorised.

Both return slant delays in metres for the given geometry. Klobuchar follows IS-GPS-200
20.3.3.5.2.5 (GPS L1 delay; scale by (f_L1/f)^2 for other frequencies). Saastamoinen uses a
standard atmosphere (1013.25 hPa, 15 C, 70 % humidity at sea level) with the 1/cos(z) mapping,
as RTKLIB's ``tropmodel`` does.
"""

from __future__ import annotations

import numpy as np

from .constants import C_M_S

# Used when no navigation header gives Klobuchar parameters (RTKLIB's ion_default, 2004/1/1).
DEFAULT_KLOBUCHAR_ALPHA = np.array([0.1118e-07, -0.7451e-08, -0.5961e-07, 0.1192e-06])
DEFAULT_KLOBUCHAR_BETA = np.array([0.1167e06, -0.2294e06, -0.1311e06, 0.1049e07])


def klobuchar_delay_m(lat_rad: np.ndarray, lon_rad: np.ndarray, az_rad: np.ndarray,
                      el_rad: np.ndarray, tow_s: np.ndarray, alpha: np.ndarray,
                      beta: np.ndarray) -> np.ndarray:
    """GPS L1 ionospheric slant delay (m) from the broadcast Klobuchar model.

    Parameters
    ----------
    lat_rad, lon_rad : receiver geodetic latitude/longitude, radians (broadcastable)
    az_rad, el_rad : satellite azimuth/elevation, radians
    tow_s : GPS time of week, seconds
    alpha, beta : (4,) broadcast coefficients (s, s/sc, ...; s, s/sc, ...)
    """
    el_sc = np.asarray(el_rad) / np.pi
    lat_sc = np.asarray(lat_rad) / np.pi
    lon_sc = np.asarray(lon_rad) / np.pi
    psi = 0.0137 / (el_sc + 0.11) - 0.022  # Earth-centred angle, semicircles
    phi_i = np.clip(lat_sc + psi * np.cos(az_rad), -0.416, 0.416)
    lam_i = lon_sc + psi * np.sin(az_rad) / np.cos(phi_i * np.pi)
    phi_m = phi_i + 0.064 * np.cos((lam_i - 1.617) * np.pi)
    t = np.mod(43200.0 * lam_i + np.asarray(tow_s), 86400.0)
    f = 1.0 + 16.0 * (0.53 - el_sc) ** 3
    amp = alpha[0] + phi_m * (alpha[1] + phi_m * (alpha[2] + phi_m * alpha[3]))
    per = beta[0] + phi_m * (beta[1] + phi_m * (beta[2] + phi_m * beta[3]))
    amp = np.maximum(amp, 0.0)
    per = np.maximum(per, 72000.0)
    x = 2.0 * np.pi * (t - 50400.0) / per
    day = np.abs(x) < 1.57
    delay_s = f * (5e-9 + np.where(day, amp * (1.0 - x * x / 2.0 + x**4 / 24.0), 0.0))
    return C_M_S * delay_s


def saastamoinen_delay_m(lat_rad: np.ndarray, height_m: np.ndarray, el_rad: np.ndarray,
                         humidity: float = 0.7) -> np.ndarray:
    """Tropospheric slant delay (m), Saastamoinen model with a standard atmosphere.

    Parameters
    ----------
    lat_rad : receiver geodetic latitude, radians
    height_m : receiver ellipsoidal height, metres (delay is 0 outside -100 m ... 10 km)
    el_rad : satellite elevation, radians (delay is 0 for el <= 0)
    """
    lat = np.asarray(lat_rad, float)
    h = np.asarray(height_m, float)
    el = np.asarray(el_rad, float)
    valid = (h > -100.0) & (h < 1.0e4) & (el > 0.0)
    hgt = np.clip(h, 0.0, 1.0e4)
    pres = 1013.25 * (1.0 - 2.2557e-5 * hgt) ** 5.2568
    temp = 15.0 - 6.5e-3 * hgt + 273.16
    e = 6.108 * humidity * np.exp((17.15 * temp - 4684.0) / (temp - 38.45))
    cos_z = np.cos(np.pi / 2.0 - np.where(valid, el, 1.0))
    dry = 0.0022768 * pres / (1.0 - 0.00266 * np.cos(2.0 * lat) - 0.00028 * hgt / 1e3) / cos_z
    wet = 0.002277 * (1255.0 / temp + 0.05) * e / cos_z
    return np.where(valid, dry + wet, 0.0)
