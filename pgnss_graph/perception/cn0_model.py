"""The receiver's line-of-sight C/N0 as a function of elevation, learnt from its own data.

NLOS signals arrive weaker than LOS ones at the same elevation (a reflection loses several dB).
The LOS level is taken as an upper envelope of the receiver's C/N0 per elevation bin (the 85th
percentile, made monotonic in elevation), so no receiver model has to be assumed; a signal whose
C/N0 is ``deficit`` dB below it is consistent with NLOS. Used to confirm geometric NLOS flags.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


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


class Cn0Prior(BaseModel):
    """What the receiver's line-of-sight C/N0 is believed to be before any data: ``cn0_dbhz`` at
    ``el_deg`` (interpolated), held with the weight of ``weight`` signals per elevation bin.

    The default is a generic single-frequency receiver with a patch antenna (34 dB-Hz at the
    horizon, 48 at the zenith, rising as 34 + 14 sin(el)); a user who knows their receiver sets
    its curve (for example a geodetic receiver's, a few dB higher) and a larger weight.
    """

    model_config = ConfigDict(extra="forbid")
    el_deg: tuple[float, ...] = (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0)
    cn0_dbhz: tuple[float, ...] = (34.0, 37.6, 41.0, 43.9, 46.1, 47.5, 48.0)
    weight: float = Field(20.0, ge=0, description="signals per elevation bin the prior is worth")


class OnlineCn0Envelope:
    """The LOS C/N0 envelope learnt online: the ``percentile`` of the signals seen so far per
    ``bin_deg`` elevation bin, started from a prior worth ``prior.weight`` signals per bin.

    Causal by construction: :meth:`deficit_db` uses what :meth:`add` was given before. Each bin
    holds a C/N0 histogram (0.25 dB steps, 10-65 dB-Hz), so the percentile of everything seen
    is exact to the step and costs nothing to keep; the prior counts as ``weight`` samples at
    the prior's level. With ~10 satellites spread over 15 bins at 1 Hz a bin sees about one
    signal every 1-2 s, so the data outweigh a weight-20 prior after about half a minute.
    """

    STEP_DB, LO_DB, HI_DB = 0.25, 10.0, 65.0

    def __init__(self, prior: Cn0Prior | None = None, bin_deg: float = 5.0, percentile: float = 85.0) -> None:
        self.prior = prior or Cn0Prior()
        self.bin_deg = bin_deg
        self.percentile = percentile
        self.edges_deg = np.arange(0.0, 90.0 + bin_deg, bin_deg)
        self.centres_deg = 0.5 * (self.edges_deg[:-1] + self.edges_deg[1:])
        nb = int(round((self.HI_DB - self.LO_DB) / self.STEP_DB))
        self.hist = np.zeros((self.centres_deg.size, nb))
        self.n_added = 0
        self._levels: np.ndarray | None = None

    def add(self, el_rad: np.ndarray, cn0_dbhz: np.ndarray) -> None:
        el = np.degrees(np.asarray(el_rad, float))
        c = np.asarray(cn0_dbhz, float)
        ok = np.isfinite(el) & np.isfinite(c) & (el >= 0.0)
        if not ok.any():
            return
        b = np.clip((el[ok] / self.bin_deg).astype(int), 0, self.centres_deg.size - 1)
        j = np.clip(((c[ok] - self.LO_DB) / self.STEP_DB).astype(int), 0, self.hist.shape[1] - 1)
        np.add.at(self.hist, (b, j), 1.0)
        self.n_added += int(ok.sum())
        self._levels = None

    def levels(self) -> np.ndarray:
        """(n_bins,) the LOS level per elevation bin now (dB-Hz), monotonic in elevation."""
        if self._levels is None:
            prior = np.interp(self.centres_deg, self.prior.el_deg, self.prior.cn0_dbhz)
            h = self.hist.copy()
            jp = np.clip(((prior - self.LO_DB) / self.STEP_DB).astype(int), 0, h.shape[1] - 1)
            h[np.arange(h.shape[0]), jp] += self.prior.weight
            cum = np.cumsum(h, axis=1)
            tot = cum[:, -1:]
            idx = np.argmax(cum >= (self.percentile / 100.0) * tot, axis=1)
            lv = self.LO_DB + (idx + 0.5) * self.STEP_DB
            self._levels = np.maximum.accumulate(lv)  # LOS C/N0 does not fall with elevation
        return self._levels

    def level(self, el_rad: np.ndarray) -> np.ndarray:
        return np.interp(np.degrees(np.asarray(el_rad, float)), self.centres_deg, self.levels())

    def deficit_db(self, el_rad: np.ndarray, cn0_dbhz: np.ndarray) -> np.ndarray:
        """How far below the LOS level each signal is (dB; NaN C/N0 -> 0)."""
        d = self.level(el_rad) - np.asarray(cn0_dbhz, float)
        return np.where(np.isfinite(d), d, 0.0)

    def frozen(self) -> Cn0Envelope:
        """The envelope as it is now (for offline re-decisions)."""
        return Cn0Envelope(self.centres_deg.copy(), self.levels().copy())
