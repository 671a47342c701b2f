"""Decisions at the true position: what the city model's rules would do with a perfect prediction.

An oracle, for the evaluation only: the city methods (``wls_city``, ``fgo_city_*``) are run a
second time with every NLOS decision taken at the true antenna position, with no uncertainty
(so no robust share, no shadow matching), the same rules and floors otherwise. The gap between
a method and its oracle is what better predictions could still gain; the gap between the plain
method and the oracle is all the model can give with these rules.
"""

from __future__ import annotations

import numpy as np

from ..frames import EnuFrame
from ..trajectory import Trajectory
from .metrics import interp_truth


class TruthDecider:
    """Wraps a navigator's :class:`~pgnss_graph.navigation.nlos.NlosDecider`: each epoch is
    decided with the antenna at the truth (interpolated within ``max_gap_s``); an epoch without
    truth is decided at the navigator's prediction as usual."""

    def __init__(self, decider, truth: Trajectory, frame: EnuFrame, max_gap_s: float = 1.5) -> None:
        self.inner = decider
        self.truth = truth
        self.frame = frame
        self.max_gap_s = max_gap_s

    def __getattr__(self, name):  # envelope, city, settings: the wrapped decider's
        return getattr(self.inner, name)

    def decide(self, ep, R_enu_body, t_enu_body_m, lidar_epoch=None, sigma_h_m=None):
        p = interp_truth(self.truth, np.array([ep.t_s]), self.max_gap_s)[0]
        if not np.isfinite(p).all():
            return self.inner.decide(ep, R_enu_body, t_enu_body_m, lidar_epoch, sigma_h_m)
        R = np.asarray(R_enu_body, float)
        body = self.frame.to_enu(p) - R @ self.inner.lever
        return self.inner.decide(ep, R, body, lidar_epoch, None)


__all__ = ["TruthDecider"]
