"""GNSS outages: when a navigator predicts a state although no GNSS epoch came.

Tunnels, underpasses, receiver resets and blackouts leave the event stream without GNSS epochs
for seconds to minutes. A navigator must still say where it is, at the rate it usually does:
:class:`OutageBridge` learns the GNSS interval from the first epoch steps (causally) and says
when the data's clock shows an epoch missing: 1.75 intervals after the last state (irregular
5 Hz spacing reaches 1.5), then every interval while the outage lasts. The navigator then
processes an empty epoch (:meth:`~pgnss_graph.gnss.epochs.GnssEpoch.empty`): motion model,
odometry, city-model matches and IMU as far as it has them, status 'predicted'.

The predicted state is placed at the time of the event that showed the epoch missing (a LiDAR
frame, IMU samples), before that event is used: it rests on data stamped before it only, and
its LiDAR products are those of the frame just before, as a GNSS epoch's are. When only the
next GNSS epoch shows the gap (no other sensor), the states are placed on the GNSS grid.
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

    def due(self, t_last_s: float | None, t_now_s: float, in_outage: bool) -> bool:
        """Whether the data's clock ``t_now_s`` shows a GNSS epoch missing after the last state
        at ``t_last_s`` (``in_outage``: that state was itself predicted)."""
        iv = self.interval_s
        if not self.enabled or iv is None or t_last_s is None:
            return False
        return t_now_s >= t_last_s + (1.0 if in_outage else 1.75) * iv - 1e-9

    def times(self, t_last_s: float, t_now_s: float, in_outage: bool, gnss: bool) -> list[float]:
        """Times of the predicted states an event at ``t_now_s`` calls for: its own time when it
        shows an epoch missing, or for a GNSS epoch (``gnss``) the grid between (see ``grid``).
        An event stamped on the GNSS grid itself calls for none: the epoch of that time may
        follow it with the same stamp (IMU samples on whole seconds came before the epoch of the
        same second, which then found a predicted state at its own time)."""
        if gnss:
            return self.grid(t_last_s, t_now_s, in_outage)
        if not self.due(t_last_s, t_now_s, in_outage) or self.on_grid(t_now_s):
            return []
        return [t_now_s]

    def on_grid(self, t_s: float, tol_s: float = 1e-6) -> bool:
        """Whether ``t_s`` is a time a GNSS epoch would carry (the last epoch plus whole intervals)."""
        iv = self.interval_s
        if iv is None or self._t_real is None:
            return False
        n = round((t_s - self._t_real) / iv)
        return n >= 1 and abs(t_s - (self._t_real + n * iv)) <= tol_s

    def grid(self, t_last_s: float, t_epoch_s: float, in_outage: bool) -> list[float]:
        """Predicted times on the GNSS grid between the last state and a GNSS epoch at
        ``t_epoch_s`` that comes after a gap (none when it is only late)."""
        iv = self.interval_s
        out: list[float] = []
        if not self.due(t_last_s, t_epoch_s, in_outage):
            return out
        t = t_last_s + iv
        while t <= t_epoch_s - 0.75 * iv + 1e-9:
            out.append(t)
            t += iv
        return out


__all__ = ["OutageBridge"]
