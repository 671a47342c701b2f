"""Constructed GNSS epochs with known truth (no city, no files): for estimator tests and benchmarks.

A body drives east at 8 m/s and then turns north; nine satellites (five GPS, four BeiDou) sit at
fixed azimuths/elevations drifting slowly across the sky; pseudoranges and pseudorange rates are
generated with the exact models of the factors plus optional white noise.
"""

from __future__ import annotations

import numpy as np

from ..frames import EnuFrame, geodetic_to_ecef
from ..gnss.constants import C_M_S
from ..gnss.epochs import GnssEpoch
from ..gnss.geometry import geometric_range_m

FRAME = EnuFrame.at(geodetic_to_ecef(np.deg2rad(22.3), np.deg2rad(114.17), 5.0))
LEVER_ARM_M = np.array([-0.3, 0.0, 1.45])
_AZEL = [(0, 80), (60, 40), (130, 25), (200, 55), (290, 30), (20, 35), (170, 60), (250, 20), (330, 65)]
_SYS = ["G"] * 5 + ["C"] * 4


def _truth(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = 8.0 * t
    y = np.where(t > 20, 0.2 * (t - 20) ** 2, 0.0)
    # Long sequences: keep turning gently so the speed stays urban.
    y = np.where(t > 60, 0.2 * 40**2 + 16.0 * (t - 60), y)
    vx = np.full_like(t, 8.0)
    vy = np.where(t > 20, np.minimum(0.4 * (t - 20), 16.0), 0.0)
    return np.column_stack([x, y, np.full_like(t, 0.5)]), np.column_stack([vx, vy, 0 * t])


def _yaw_rot(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def synthetic_epochs(n: int = 40, sigma_m: float = 0.0, seed: int = 0, t0_s: float = 1.4e9,
                     frame: EnuFrame = FRAME, lever_arm_m: np.ndarray = LEVER_ARM_M
                     ) -> tuple[list[GnssEpoch], np.ndarray]:
    """``n`` one-second epochs and the true antenna ECEF positions (n, 3)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    pos, vel = _truth(t)
    clk = {"G": 1e-4 + 2e-8 * t, "C": 1e-4 + 3e-8 + 2e-8 * t}
    eps, truth_ant = [], []
    m = len(_SYS)
    for k in range(n):
        r = _yaw_rot(np.arctan2(vel[k, 1], vel[k, 0]))
        ant_enu = pos[k] + r @ lever_arm_m
        ant = frame.to_ecef(ant_enu)
        truth_ant.append(ant)
        sats, svel = [], []
        for az, el in _AZEL:
            a, h = np.deg2rad(az + 0.2 * k), np.deg2rad(el)
            d = np.array([np.sin(a) * np.cos(h), np.cos(a) * np.cos(h), np.sin(h)])
            sats.append(frame.to_ecef(ant_enu + 2.05e7 * d))
            svel.append(frame.R_enu_ecef.T @ np.array([2000.0, -1000.0, 500.0]) * (1 if az < 180 else -1))
        sats, svel = np.array(sats), np.array(svel)
        rng_m, los = geometric_range_m(sats, ant)
        c = np.array([clk[s][k] for s in _SYS])
        sat_clk = np.full(m, 5e-5)
        pr = rng_m + C_M_S * (c - sat_clk) + sigma_m * rng.standard_normal(m)
        v_ant = frame.R_enu_ecef.T @ vel[k]
        rate = (np.einsum("ij,ij->i", los, svel - v_ant) + C_M_S * 2e-8
                + 0.05 * sigma_m * rng.standard_normal(m))
        eps.append(GnssEpoch(
            index=k, t_s=t0_s + t[k], sat=np.array([f"{s}{i:02d}" for i, s in enumerate(_SYS)]),
            system=np.array(_SYS), pr_m=pr, pr_sigma_m=np.full(m, max(sigma_m, 0.5)),
            sat_pos_ecef_m=sats, sat_vel_ecef_m_s=svel, sat_clk_s=sat_clk, sat_clk_drift_s_s=np.zeros(m),
            rate_m_s=rate, rate_sigma_m_s=np.full(m, 0.1), wavelength_m=np.full(m, 0.19),
            el_rad=np.full(m, 0.7), az_rad=np.zeros(m), cn0_dbhz=np.full(m, 45.0),
            spp_ecef_m=ant + rng.normal(0, 5.0, 3), spp_clock_s={"G": clk["G"][k], "C": clk["C"][k]},
            correction_m=np.zeros(m)))
    return eps, np.array(truth_ant)
