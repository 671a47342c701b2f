"""Robust kernels per factor type from configuration."""

from __future__ import annotations

from enum import Enum

import gtsam


class Kernel(str, Enum):
    NONE = "none"
    HUBER = "huber"
    CAUCHY = "cauchy"
    DCS = "dcs"


def robustify(model: gtsam.noiseModel.Base, kernel: Kernel | str, k: float) -> gtsam.noiseModel.Base:
    """Wrap a Gaussian noise model with an M-estimator (``k`` on the whitened error)."""
    kind = Kernel(kernel)
    if kind is Kernel.NONE:
        return model
    est = {Kernel.HUBER: gtsam.noiseModel.mEstimator.Huber,
           Kernel.CAUCHY: gtsam.noiseModel.mEstimator.Cauchy,
           Kernel.DCS: gtsam.noiseModel.mEstimator.DCS}[kind].Create(k)
    return gtsam.noiseModel.Robust.Create(est, model)
