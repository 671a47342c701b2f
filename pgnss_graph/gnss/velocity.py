"""Snapshot receiver velocity and clock drift from Doppler (robust least squares per epoch).

Model per satellite (m/s): -lambda D = los . (v_sat - v_rx) + c (d_rx - d_sat), unknowns v_rx
(ECEF, 3) and d_rx (s/s, common to all constellations). Solved by Cauchy-reweighted least squares
at the snapshot position; used to initialise the estimators.
"""

from __future__ import annotations

import numpy as np

from .constants import C_M_S
from .epochs import GnssEpoch


def doppler_velocity(ep: GnssEpoch, rx_ecef_m: np.ndarray, k_cauchy: float = 2.0,
                     iterations: int = 6) -> tuple[np.ndarray, float, int]:
    """(v_rx ECEF (3,), drift s/s, n used); NaNs when fewer than 4 Doppler measurements."""
    m = np.isfinite(ep.rate_m_s)
    if m.sum() < 4 or not np.all(np.isfinite(rx_ecef_m)):
        return np.full(3, np.nan), float("nan"), int(m.sum())
    d = ep.sat_pos_ecef_m[m] - rx_ecef_m
    los = d / np.linalg.norm(d, axis=1, keepdims=True)
    y = ep.rate_m_s[m] - np.einsum("ij,ij->i", los, ep.sat_vel_ecef_m_s[m]) + C_M_S * ep.sat_clk_drift_s_s[m]
    a = np.hstack([-los, np.ones((los.shape[0], 1))])  # unknowns v (m/s), c d (m/s)
    w0 = 1.0 / ep.rate_sigma_m_s[m] ** 2
    w = w0.copy()
    x = np.zeros(4)
    for _ in range(iterations):
        aw = a * w[:, None]
        try:
            x = np.linalg.solve(a.T @ aw, aw.T @ y)
        except np.linalg.LinAlgError:
            return np.full(3, np.nan), float("nan"), int(m.sum())
        u = (y - a @ x) * np.sqrt(w0)
        w = w0 / (1.0 + (u / k_cauchy) ** 2)
    return x[:3], x[3] / C_M_S, int(m.sum())
