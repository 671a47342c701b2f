"""The pseudorange noise model's scale, learnt online from recent epochs' residuals at the prediction.

The variance model (``gnss.weighting``) has one free scale, sigma0 (3 m at the zenith, the
order RTKLIB and the snapshot WLS use). Real double differences say it is 2-5 times too large
for a survey receiver's code (``pgnss dd-consistency``: variance scales 0.04-0.21), and so does
the simulator in open streets. A graph that states its GNSS four times too uncertain lets every
other sensor outweigh it: in ``family_arctic`` (open sky, the graph's GNSS alone 0.22 m off at a
stated 0.96 m) the city-model matches, 1.1 m off with a shared map bias, pulled the fusion to
0.69 m. In a deep canyon the same sigma0 can be too small. No one value holds for every
receiver and street, and the residuals say which holds here.

The estimate is innovation-based (the adaptive Kalman filter's IAE, Mohamed & Schwarz 1999):
each epoch's signals after the NLOS decisions are compared with the ranges from the
navigator's prediction, made before the epoch (``gnss.consistency.residuals_at``: each
constellation's median taken off for its clock, normalised by the model's sigmas). Their
squares over the epochs of the last ``window_s`` seconds give the scale, sqrt(median / 0.455)
(0.455: the median of a chi-square of one degree of freedom) or, with ``mean_square``,
sqrt(mean). The prediction's own error adds to every residual, so the scale errs high (the
GNSS weighs less), never low. Not the residuals of the epoch's own fit: where few signals are
left a fit absorbs their errors (``family_midtown``: post-fit residuals said 0.08 of the model
while its fixes were tens of metres off, and the UKF that believed them went 196 m off), and a
fit spreads one missed reflection over every residual. At the prediction a missed reflection
stays in its own residual, an outlier the median ignores. The scale is clipped to
[``min_scale``, ``max_scale``] and is 1 until ``min_residuals`` residuals have been seen; the
default ``max_scale`` 1 leaves misfits larger than the model to the robust kernels and gates.
Causal: an epoch's scale uses that epoch, the prediction from earlier ones, and earlier epochs.

Written here rather than taken from a library: GTSAM's noise models have no online variance
estimate, and the estimate needs the NLOS decisions, which are this package's.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from enum import Enum

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .consistency import residuals_at
from .epochs import GnssEpoch

_CHI2_1_MEDIAN = 0.454936423119572  # median of a chi-square with one degree of freedom


class ScaleStatistic(str, Enum):
    """Which variance the scale estimates. ``median``: the core's (robust: the graph's kernels
    and the UKF's gate take the tails). ``mean_square``: every residual's, tails included (tried
    for the UKF: worse on the calibration canyon, 1.93 against 1.20 m; left as an option)."""

    MEDIAN = "median"
    MEAN_SQUARE = "mean_square"


class NoiseScaleSettings(BaseModel):
    """How the pseudorange sigmas are scaled by their recent residuals (:mod:`gnss.noise_scale`)."""

    model_config = ConfigDict(extra="forbid")
    enabled: bool = True
    statistic: ScaleStatistic = ScaleStatistic.MEDIAN
    window_s: float = Field(30.0, gt=0, description="the epochs whose residuals set the scale")
    min_residuals: int = Field(30, ge=1, description="residuals needed before the scale leaves 1")
    # a floor against a window of lucky residuals; on the calibration canyons the scale stays
    # above it (0.09 / 0.07 at least, medians 0.14 / 0.11 for the fusion's decided signals)
    min_scale: float = Field(0.05, gt=0)
    max_scale: float = Field(1.0, gt=0)


def scaled_epoch(ep: GnssEpoch, scale: float) -> GnssEpoch:
    """The epoch with its pseudorange (and single-difference) sigmas times ``scale``; the
    Doppler's are the tracking loop's and stay."""
    if scale == 1.0:
        return ep
    sd = ep.sd_sigma_m * scale if ep.sd_sigma_m is not None else None
    return dataclasses.replace(ep, pr_sigma_m=ep.pr_sigma_m * scale, sd_sigma_m=sd)


class NoiseScale:
    """The running scale (see the module docstring). ``update`` takes each epoch's signals after
    the NLOS decisions, in time order, and returns the scale for that epoch."""

    def __init__(self, settings: NoiseScaleSettings | None = None, single_differences: bool = False) -> None:
        self.s = settings or NoiseScaleSettings()
        self.single_differences = single_differences
        self._window: deque[tuple[float, np.ndarray]] = deque()
        self.history: list[tuple[float, float]] = []  # (t_s, scale)

    def update(self, used: GnssEpoch, antenna_ecef_m: np.ndarray) -> float:
        """The scale for the epoch ``used`` (its signals after the NLOS decisions, at the
        model's sigmas), from its residuals at ``antenna_ecef_m`` (the navigator's prediction,
        ECEF metres) and those of the window's earlier epochs."""
        if not self.s.enabled:
            return 1.0
        t = float(used.t_s)
        if self._window and t < self._window[-1][0]:
            self._window.clear()  # a new pass over the data
        z = residuals_at(used, antenna_ecef_m, self.single_differences, unbiased=True)
        if z.size:
            self._window.append((t, z ** 2))
        while self._window and t - self._window[0][0] > self.s.window_s:
            self._window.popleft()
        scale = 1.0
        if self._window:
            z2 = np.concatenate([w for _, w in self._window])
            if z2.size >= self.s.min_residuals:
                var = (np.median(z2) / _CHI2_1_MEDIAN if self.s.statistic == ScaleStatistic.MEDIAN
                       else float(np.mean(z2)))
                scale = float(np.clip(np.sqrt(var), self.s.min_scale, self.s.max_scale))
        self.history.append((t, scale))
        return scale

    def decide(self, decisions, ep: GnssEpoch, antenna_ecef_m: np.ndarray) -> tuple[GnssEpoch, float]:
        """(the epoch's signals after ``decisions``, their sigmas scaled; the scale). The scale
        is estimated on the decided signals at the model's own sigmas and applied to the
        receiver's noise before the decisions add their correction variances."""
        used = decisions.apply(ep)
        scale = self.update(used, antenna_ecef_m)
        return (used if scale == 1.0 else decisions.apply(scaled_epoch(ep, scale))), scale


__all__ = ["NoiseScale", "NoiseScaleSettings", "ScaleStatistic", "scaled_epoch"]
