"""Event sources: a data set replayed, the simulator's output, or a user's own iterator.

- :func:`gnss_inputs` turns RINEX observations into :class:`GnssEvent` s, one per epoch, each
  from that epoch's records and what came before (snapshot fix, atmosphere at it, base
  corrections of the latest base epoch at or before it): a file computed at once gives the
  same epochs as a live receiver's stream, vectorised.
- :func:`lidar_events` reads frames from a bag, KITTI or PCD folder; :func:`imu_events` (in
  :mod:`.events`) batches IMU samples between the other events.
- :func:`replay` interleaves them in time order for a navigator.
- A user's driver yields the same event types (see the README's API example).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from ..datasets.ros_messages import unix_ns_to_gps
from ..estimators.settings import GraphSettings
from ..gnss.dgnss import record_corrections
from ..gnss.epochs import build_epochs
from ..gnss.observables import CodeObservables, code_observables
from ..gnss.rinex import NavData, Observations
from ..gnss.spp import SnapshotSolution, SppConfig, solve_snapshot
from ..sensors.imu import ImuStream
from .events import Event, GnssEvent, LidarEvent, imu_events, merge


@dataclass
class GnssInputs:
    """The GNSS side of a data set, ready for the estimators.

    Attributes
    ----------
    events : one :class:`GnssEvent` per rover epoch (time order)
    rover, base : code observables (``GnssEpoch.rec_index`` indexes ``rover``'s records)
    wls : the snapshot WLS solution of every epoch (each from its own epoch only)
    systems : constellations with a receiver clock
    """

    events: list[GnssEvent]
    rover: CodeObservables
    base: CodeObservables | None
    wls: SnapshotSolution
    systems: list[str]

    @property
    def t_s(self) -> np.ndarray:
        return np.array([e.t_s for e in self.events])


def gnss_inputs(rover: Observations, nav: NavData, systems: str, graph: GraphSettings | None = None,
                spp: SppConfig | None = None, base: Observations | None = None,
                base_pos_ecef_m: np.ndarray | None = None, rover_code: CodeObservables | None = None,
                base_code: CodeObservables | None = None, wls: SnapshotSolution | None = None) -> GnssInputs:
    """GNSS events of a rover file (and base file): see the module docstring.

    ``rover_code``/``base_code``/``wls`` may be passed when the caller computed them already.
    """
    g = graph or GraphSettings()
    rc = rover_code if rover_code is not None else code_observables(rover, nav, systems)
    bc = base_code if base_code is not None else (code_observables(base, nav, systems) if base is not None else None)
    x0 = rover.header.approx_pos_ecef_m
    if wls is None:
        wls = solve_snapshot(rc, spp or SppConfig.for_method("wls"), nav, x0_ecef_m=x0, method="wls")
    corr = var = None
    if bc is not None and base_pos_ecef_m is not None:
        corr, var, _ = record_corrections(rc, bc, base_pos_ecef_m, SppConfig(elev_mask_deg=g.elev_mask_deg, iono=False),
                                          causal=True)
    epochs = build_epochs(rc, wls, nav, g.elev_mask_deg, g.cn0_mask_dbhz, g.pseudorange_sigma0_m,
                          g.doppler_sigma_m_s, corr, var, interval_s=rover.header.interval_s, x0_ecef_m=x0)
    return GnssInputs([GnssEvent(e.t_s, e) for e in epochs], rc, bc, wls, list(wls.clock_systems))


def lidar_events(source: str | Path, topic: str = "/lidar/points", rate_hz: float = 10.0) -> Iterator[LidarEvent]:
    """LiDAR frames of a bag, KITTI or PCD source as events (stamp: sweep start, GPS seconds)."""
    from ..datasets.lidar_files import iter_frames

    for i, fr in enumerate(iter_frames(source, topic, rate_hz)):
        yield LidarEvent(unix_ns_to_gps(fr.stamp_ns), fr, i)


def replay(gnss: Iterable[GnssEvent], lidar: Iterable[LidarEvent] | None = None,
           imu: ImuStream | None = None, t_end_s: float | None = None) -> Iterator[Event]:
    """Events of a data set in time order: GNSS epochs, LiDAR frames and the IMU samples batched
    between them (``t_end_s``: stop after this time, as if the files ended there)."""
    gnss = list(gnss)
    streams: list[Iterable[Event]] = [gnss]
    if lidar is not None:
        streams.append(lidar)
    if imu is not None and len(imu):
        # chunks end at each GNSS epoch and every 0.1 s between, so each frame sees its samples
        t = np.array([e.t_s for e in gnss], float)
        cuts = np.unique(np.concatenate([t, np.arange(imu.t_s[0], imu.t_s[-1] + 0.1, 0.1)])) if t.size else t
        streams.append(imu_events(imu, cuts))
    for ev in merge(*streams):
        if t_end_s is not None and ev.t_s > t_end_s + 1e-9:
            return
        yield ev


__all__ = ["GnssInputs", "gnss_inputs", "lidar_events", "replay"]
