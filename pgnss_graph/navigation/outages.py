"""GNSS outages: when a navigator predicts a state although no GNSS epoch came.

Tunnels, underpasses, receiver resets and blackouts leave the event stream without GNSS epochs
for seconds to minutes. A navigator must still say where it is, at the rate it usually does:
:class:`OutageBridge` learns the GNSS interval from the first epoch steps (causally) and, once
the data's clock (any event: a LiDAR frame, IMU samples, the next GNSS epoch) runs two
intervals past the last state (an epoch skipped; irregular 5 Hz spacing reaches 1.5), names the
time of the next predicted state, one interval after the last. The navigator then
processes an empty epoch (:meth:`~pgnss_graph.gnss.epochs.GnssEpoch.empty`) at that time:
motion model, odometry, city-model matches and IMU as far as it has them, status 'predicted'.
"""

from __future__ import annotations

import numpy as np


class OutageBridge:
    """Times of predicted states through GNSS outages.

    Parameters
    ----------
    enabled : False: never predict (the next epoch joins the last across the gap)
    n_steps : how many first epoch steps the interval is learnt from (their median)
    """

    def __init__(self, enabled: bool = True, n_steps: int = 10) -> None:
        self.enabled = enabled
        self.n_steps = n_steps
        self._steps: list[float] = []
        self._t_real: float | None = None

    def on_epoch(self, t_s: float) -> None:
        """A GNSS epoch (not a predicted one) at ``t_s``."""
        if self._t_real is not None and len(self._steps) < self.n_steps and t_s > self._t_real:
            self._steps.append(t_s - self._t_real)
        self._t_real = t_s

    @property
    def interval_s(self) -> float | None:
        """The GNSS interval learnt so far (s), None before two epochs."""
        return float(np.median(self._steps)) if self._steps else None

    def due(self, t_last_s: float | None, t_now_s: float) -> float | None:
        """Time of the next predicted state after the last state at ``t_last_s``, when the
        data's clock ``t_now_s`` calls for one; else None."""
        iv = self.interval_s
        if not self.enabled or iv is None or t_last_s is None:
            return None
        return t_last_s + iv if t_now_s >= t_last_s + 2.0 * iv - 1e-9 else None


__all__ = ["OutageBridge"]
