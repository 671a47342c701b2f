"""Pseudorange variance models.

Herrera et al. (2016, "goGPS: open-source MATLAB software", GPS Solutions 20) elevation and C/N0
weighting, the scheme Wen et al. use for WLS. With satellite elevation theta and C/N0 S (dB-Hz):

    q(theta, S) = 1 / sin^2(theta) * ( 10^(-(S - T)/a) * ((A / 10^(-(F - T)/a) - 1) * (S - T)/(F - T) + 1) )
                                                             for S < T
    q(theta, S) = 1                                          for S >= T

with T = 50 dB-Hz (threshold), F = 10 dB-Hz, A = 30, a = 30 (goGPS defaults). q is a variance
factor (1 = best); the pseudorange variance is sigma0^2 * q. Where C/N0 is missing, the
elevation term alone is used (S is taken as F + (T - F)/2).
"""

from __future__ import annotations

import numpy as np

HERRERA_T_DBHZ = 50.0
HERRERA_F_DBHZ = 10.0
HERRERA_A = 30.0
HERRERA_SMALL_A = 30.0


def herrera_variance_factor(el_rad: np.ndarray, cn0_dbhz: np.ndarray) -> np.ndarray:
    """Variance factor q (dimensionless, >= 1 at high C/N0) of Herrera et al. Shapes (n,)."""
    el = np.maximum(np.asarray(el_rad, float), np.deg2rad(1.0))
    s = np.asarray(cn0_dbhz, float)
    s = np.where(np.isfinite(s), s, 0.5 * (HERRERA_T_DBHZ + HERRERA_F_DBHZ))
    t, f, big_a, a = HERRERA_T_DBHZ, HERRERA_F_DBHZ, HERRERA_A, HERRERA_SMALL_A
    snr = 10.0 ** (-(s - t) / a) * ((big_a / 10.0 ** (-(f - t) / a) - 1.0) * (s - t) / (f - t) + 1.0)
    q = snr / np.sin(el) ** 2
    return np.where(s >= t, 1.0, q)


def elevation_variance_factor(el_rad: np.ndarray) -> np.ndarray:
    """1 / sin^2(el): the elevation-only model."""
    el = np.maximum(np.asarray(el_rad, float), np.deg2rad(1.0))
    return 1.0 / np.sin(el) ** 2


#: C/N0 where a record has none (Herrera's midpoint, F + (T - F)/2)
MISSING_CN0_DBHZ = 0.5 * (HERRERA_T_DBHZ + HERRERA_F_DBHZ)


def snr_variance_m2(cn0_dbhz: np.ndarray, sigma_at_45dbhz_m: float, floor_m: float = 0.0) -> np.ndarray:
    """C/N0 (SNR) pseudorange variance, m^2: ``floor^2 + sigma45^2 * 10^(-(C/N0 - 45 dB-Hz)/10)``.

    The code loop's thermal-noise variance is inversely proportional to the linear c/n0 (the
    DLL jitter formula), so the second term is that law scaled to ``sigma_at_45dbhz_m`` at
    45 dB-Hz; ``floor_m`` is what does not shrink with the signal's power (multipath, residual
    atmosphere). This is the SIGMA-epsilon form (Hartinger & Brunner 1999) of the SNR-based
    covariance Shetty & Gao use for the double-differenced pseudoranges of their GPS-LiDAR
    fusion (ION GNSS+ 2017); the constants are this project's. No elevation term: a low signal
    is weighted by what its C/N0 says of it, a blocked high one too. Shapes (n,).
    """
    s = np.asarray(cn0_dbhz, float)
    s = np.where(np.isfinite(s), s, MISSING_CN0_DBHZ)
    return floor_m**2 + sigma_at_45dbhz_m**2 * 10.0 ** (-(s - 45.0) / 10.0)


#: the pseudorange variance models :func:`pseudorange_variance_m2` knows
VARIANCE_MODELS = ("herrera", "snr")


def pseudorange_variance_m2(model: str, el_rad: np.ndarray, cn0_dbhz: np.ndarray, sigma0_m: float,
                            snr_floor_m: float = 0.5) -> np.ndarray:
    """Pseudorange variance (n,), m^2, of one of :data:`VARIANCE_MODELS`.

    ``herrera``: ``sigma0_m^2 * q(el, C/N0)`` (:func:`herrera_variance_factor`); ``snr``:
    :func:`snr_variance_m2` with ``sigma0_m`` at 45 dB-Hz and ``snr_floor_m`` (no elevation term).
    The rover's and the base's records take the same model, as Shetty & Gao's eqs. 20-21 do for
    the user and the reference receiver.
    """
    if model == "herrera":
        el = np.asarray(el_rad, float)
        return sigma0_m**2 * herrera_variance_factor(np.where(np.isfinite(el), el, np.pi / 2), cn0_dbhz)
    if model == "snr":
        return snr_variance_m2(cn0_dbhz, sigma0_m, snr_floor_m)
    raise ValueError(f"unknown pseudorange variance model {model!r} (one of {', '.join(VARIANCE_MODELS)})")
