"""The events a navigator consumes: GNSS epochs, LiDAR frames and IMU samples, each stamped.

A source (a replayed data set, the simulator's output, a user's own driver) yields them in time
order; :func:`merge` interleaves separate streams. At equal stamps the order is IMU, LiDAR,
GNSS: a GNSS epoch at t sees every sample and frame stamped at or before t, nothing later.

Time is GPS seconds (continuous, float). A LiDAR frame is stamped at the start of its sweep
(ROS convention), so the frame stamped just before an epoch reaches up to one sweep (0.1 s at
10 Hz) past it: a live system outputs that epoch once the sweep has arrived.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Iterable, Iterator, Union

from ..datasets.rosbag_source import PointCloudFrame
from ..gnss.epochs import GnssEpoch
from ..sensors.imu import ImuStream

_ORDER = {"imu": 0, "lidar": 1, "gnss": 2}


@dataclass(frozen=True)
class GnssEvent:
    """One receiver epoch, measurements ready for the estimators.

    Attributes
    ----------
    t_s : nominal epoch time, GPS seconds (``epoch.t_s``)
    epoch : pseudoranges corrected for the atmosphere, weights, Doppler rates, satellite states,
        single differences against the base when there is one (:class:`GnssEpoch`)
    """

    t_s: float
    epoch: GnssEpoch
    kind: str = "gnss"


@dataclass(frozen=True)
class LidarEvent:
    """One LiDAR frame (sensor frame points), stamped at the start of its sweep."""

    t_s: float
    frame: PointCloudFrame
    index: int = -1
    kind: str = "lidar"


@dataclass(frozen=True)
class ImuEvent:
    """IMU samples (body frame) up to ``t_s``, the stamp of the last one."""

    t_s: float
    samples: ImuStream
    kind: str = "imu"


Event = Union[GnssEvent, LidarEvent, ImuEvent]


def sort_key(ev: Event) -> tuple[float, int]:
    # stamps from integer nanoseconds and epoch times from tags differ by float rounding:
    # compare them to the microsecond, so a frame stamped at the epoch comes before it
    return (round(float(ev.t_s), 6), _ORDER[ev.kind])


def merge(*streams: Iterable[Event]) -> Iterator[Event]:
    """Interleave time-ordered event streams into one (lazily; each stream is read once)."""
    return heapq.merge(*streams, key=sort_key)


def imu_events(imu: ImuStream, cut_times_s: Iterable[float]) -> Iterator[ImuEvent]:
    """The samples of ``imu`` in chunks ending at each of ``cut_times_s`` (sorted), and the rest:
    an IMU message stream batched between the other events, so that each chunk arrives before
    the event stamped at its end."""
    t_prev = -float("inf")
    for t in list(cut_times_s) + [float("inf")]:
        chunk = imu.slice(t_prev, t)
        if len(chunk):
            yield ImuEvent(float(chunk.t_s[-1]), chunk)
        t_prev = t


class OrderChecker:
    """Raises on an event older than the last one (a source that is not time-ordered)."""

    def __init__(self) -> None:
        self.last: tuple[float, int] | None = None

    def __call__(self, ev: Event) -> None:
        from ..errors import PgnssError

        key = sort_key(ev)
        if self.last is not None and key < self.last:
            raise PgnssError(f"events out of time order: a {ev.kind} event at t={ev.t_s:.3f} s "
                             f"after one at t={self.last[0]:.3f} s")
        self.last = key


__all__ = ["GnssEvent", "LidarEvent", "ImuEvent", "Event", "merge", "imu_events", "sort_key", "OrderChecker"]
