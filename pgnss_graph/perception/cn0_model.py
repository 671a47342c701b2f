"""The receiver's line-of-sight C/N0 as a function of elevation, learnt from its own data.

NLOS signals arrive weaker than LOS ones at the same elevation (a reflection loses several dB).
The LOS level is taken as an upper envelope of the receiver's C/N0 per elevation bin (the 85th
percentile, made monotonic in elevation), so no receiver model has to be assumed; a signal whose
C/N0 is ``deficit`` dB below it is consistent with NLOS. Used to confirm geometric NLOS flags.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Cn0Envelope:
    el_deg: np.ndarray
    cn0_dbhz: np.ndarray

    @classmethod
    def fit(cls, el_rad: np.ndarray, cn0_dbhz: np.ndarray, bin_deg: float = 5.0,
            percentile: float = 85.0, min_count: int = 20) -> "Cn0Envelope":
        el = np.degrees(np.asarray(el_rad, float))
        c = np.asarray(cn0_dbhz, float)
        ok = np.isfinite(el) & np.isfinite(c)
        el, c = el[ok], c[ok]
        edges = np.arange(0.0, 90.0 + bin_deg, bin_deg)
        centres, levels = [], []
        for lo, hi in zip(edges[:-1], edges[1:]):
            m = (el >= lo) & (el < hi)
            if m.sum() >= min_count:
                centres.append(0.5 * (lo + hi))
                levels.append(np.percentile(c[m], percentile))
        if not centres:
            centres, levels = [45.0], [np.percentile(c, percentile) if c.size else 45.0]
        levels = np.maximum.accumulate(np.array(levels))  # LOS C/N0 does not fall with elevation
        return cls(np.array(centres), levels)

    def level(self, el_rad: np.ndarray) -> np.ndarray:
        return np.interp(np.degrees(np.asarray(el_rad, float)), self.el_deg, self.cn0_dbhz)

    def deficit_db(self, el_rad: np.ndarray, cn0_dbhz: np.ndarray) -> np.ndarray:
        """How far below the LOS level each signal is (dB; NaN C/N0 -> 0)."""
        d = self.level(el_rad) - np.asarray(cn0_dbhz, float)
        return np.where(np.isfinite(d), d, 0.0)
