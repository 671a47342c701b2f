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
from ..estimators.settings import GraphSettings, PseudorangeVariance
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
        corr, var, _ = _base_corrections(rc, bc, base_pos_ecef_m, g)
    epochs = build_epochs(rc, wls, nav, g.elev_mask_deg, g.cn0_mask_dbhz, g.pseudorange_sigma0_m,
                          g.doppler_sigma_m_s, corr, var, interval_s=rover.header.interval_s, x0_ecef_m=x0,
                          variance_model=PseudorangeVariance(g.pseudorange_variance).value, snr_floor_m=g.snr_floor_m)
    return GnssInputs([GnssEvent(e.t_s, e) for e in epochs], rc, bc, wls, list(wls.clock_systems))


class GnssEventBuilder:
    """GNSS events one receiver epoch at a time, for a live stream: feed each rover epoch as it
    arrives (``event``) and each base epoch (``push_base``); the result is the event
    :func:`gnss_inputs` makes of that epoch from a whole file, exactly (``tests/navigation``).

    Parameters
    ----------
    nav : the broadcast ephemerides received so far (a ``NavData``)
    systems : constellation letters;  graph : the measurement model's settings (masks, sigmas)
    base_pos_ecef_m : (3,) the base antenna, when base epochs are pushed
    x0_ecef_m : (3,) an approximate position (RINEX header) for the atmosphere before the first fix
    interval_s : the receiver's observation interval when known (else learnt from the tags)
    """

    def __init__(self, nav: NavData, systems: str, graph: GraphSettings | None = None, spp: SppConfig | None = None,
                 base_pos_ecef_m: np.ndarray | None = None, x0_ecef_m: np.ndarray | None = None,
                 interval_s: float | None = None, max_base_epochs: int = 60) -> None:
        self.nav, self.systems = nav, systems
        self.g = graph or GraphSettings()
        self.spp = spp or SppConfig.for_method("wls")
        self.base_pos = None if base_pos_ecef_m is None else np.asarray(base_pos_ecef_m, float)
        self.x0 = None if x0_ecef_m is None else np.asarray(x0_ecef_m, float)
        self.last_fix = self.x0
        self.interval_s = interval_s
        from ..gnss.epochs import EpochGrid
        self._grid = EpochGrid(interval_s)
        self._base: list[CodeObservables] = []
        self._max_base = max_base_epochs
        self.n_epochs = 0
        self.n_records = 0

    def push_base(self, base_epoch: Observations) -> None:
        """A base-station epoch (one epoch of ``Observations``), as it arrives."""
        self._base.append(code_observables(base_epoch, self.nav, self.systems))
        self._base = self._base[-self._max_base:]

    def event(self, rover_epoch: Observations) -> GnssEvent:
        """The event of one rover epoch (one epoch of ``Observations``)."""
        from ..errors import InputFileError

        g = self.g
        rc = code_observables(rover_epoch, self.nav, self.systems)
        try:
            t_s, off_s = self._grid.nominal(int(rc.epoch_week[0]), float(rc.epoch_tow_s[0]))
            nominal = (np.array([t_s]), np.array([off_s]))
        except ValueError as exc:
            raise InputFileError(rc.source or "rover stream", str(exc)) from None
        wls = solve_snapshot(rc, self.spp, self.nav, x0_ecef_m=self.x0, method="wls")
        corr = var = None
        if self._base and self.base_pos is not None:
            bc = _concat(self._base)
            corr, var, _ = _base_corrections(rc, bc, self.base_pos, g)
        (ep,) = build_epochs(rc, wls, self.nav, g.elev_mask_deg, g.cn0_mask_dbhz, g.pseudorange_sigma0_m,
                             g.doppler_sigma_m_s, corr, var, x0_ecef_m=self.last_fix, nominal_s=nominal,
                             first_index=self.n_epochs, first_record=self.n_records,
                             variance_model=PseudorangeVariance(g.pseudorange_variance).value,
                             snr_floor_m=g.snr_floor_m)
        if np.isfinite(wls.pos_ecef_m[0]).all():
            self.last_fix = wls.pos_ecef_m[0].copy()
        self.n_epochs += 1
        self.n_records += int(rc.pr_m.size)
        return GnssEvent(ep.t_s, ep)


def _base_corrections(rc: CodeObservables, bc: CodeObservables, base_pos_ecef_m: np.ndarray,
                      g: GraphSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The latest base epoch's corrections of every rover record, their variance of the graph's
    pseudorange model (rover and base alike), as a live link has them."""
    cfg = SppConfig(elev_mask_deg=g.elev_mask_deg, iono=False, sigma0_m=g.pseudorange_sigma0_m)
    return record_corrections(rc, bc, base_pos_ecef_m, cfg, causal=True,
                              variance_model=PseudorangeVariance(g.pseudorange_variance).value,
                              snr_floor_m=g.snr_floor_m)


def _concat(parts: list[CodeObservables]) -> CodeObservables:
    """Code observables of consecutive single epochs joined into one (epochs renumbered)."""
    import dataclasses

    rec = {f.name: [] for f in dataclasses.fields(CodeObservables) if f.name not in ("epoch_week", "epoch_tow_s",
                                                                                      "source")}
    weeks, tows = [], []
    for i, p in enumerate(parts):  # each part holds one epoch (number 0)
        for name in rec:
            v = getattr(p, name)
            rec[name].append(v + i if name == "epoch" else v)
        weeks.append(p.epoch_week)
        tows.append(p.epoch_tow_s)
    return CodeObservables(**{k: np.concatenate(v) for k, v in rec.items()}, epoch_week=np.concatenate(weeks),
                           epoch_tow_s=np.concatenate(tows), source=parts[0].source if parts else "")


def lidar_events(source: str | Path, topic: str = "/lidar/points", rate_hz: float = 10.0,
                 times_file: str | Path | None = None, t0_ns: int = 0) -> Iterator[LidarEvent]:
    """LiDAR frames of a bag, KITTI or PCD source as events (stamp: sweep start, GPS seconds);
    files take their stamps from ``times_file`` or ``rate_hz``, from ``t0_ns`` (UTC Unix ns)."""
    from ..datasets.lidar_files import iter_frames

    for i, fr in enumerate(iter_frames(source, topic, rate_hz, times_file, t0_ns)):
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


__all__ = ["GnssInputs", "gnss_inputs", "GnssEventBuilder", "lidar_events", "replay"]
