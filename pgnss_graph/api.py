"""The public API: load a data set, stream its events through a navigator, solve the batch, run
the UKF, evaluate, plot. The CLI and the notebooks use these and nothing private.

    import pgnss_graph as pg

    ds = pg.load_dataset("configs/run_short_test.yaml")   # simulated once, then cached
    nav = pg.navigator(ds, "fusion")                       # or "gnss"; the same causal object
    for event in ds.events():                              # GNSS epochs, LiDAR frames, IMU samples
        for est in nav.push(event):                        # zero-delay, then lag-smoothed estimates
            pass                                           # est.t_s, est.antenna_ecef_m, est.decisions
    online = nav.trajectory()                              # a pg.Trajectory (zero-delay)
    batch = pg.solve_batch(nav)                            # offline: looks ahead
    print(pg.evaluate(online, ds.truth).h_mean_m, pg.evaluate(batch, ds.truth).h_mean_m)

A live system builds :class:`~pgnss_graph.navigation.events.GnssEvent`,
:class:`~pgnss_graph.navigation.events.LidarEvent` and
:class:`~pgnss_graph.navigation.events.ImuEvent` from its own drivers and pushes them the same way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from .config import RunConfig, load_run_config
from .evaluation.metrics import ErrorStats
from .evaluation.metrics import evaluate as _evaluate
from .navigation.batch import OfflineBatch
from .navigation.events import Event
from .navigation.lidar import LidarProducts, LiveLidar, RecordedLidar
from .navigation.navigator import Navigator
from .navigation.settings import NavigatorSettings
from .navigation.sources import replay
from .navigation.ukf import UkfNavigator
from .pipeline.dataset import Dataset
from .pipeline.dataset import load_dataset as _load_dataset
from .pipeline.stages import Stages
from .sim.scenario import CONFIG_DIR
from .trajectory import Trajectory


class LoadedDataset:
    """A data set with what its estimators share: the GNSS events (built once), the LiDAR and IMU
    streams, the platform, the truth. ``config`` is the run configuration it was loaded with."""

    def __init__(self, config: RunConfig, data: Dataset) -> None:
        self.config = config
        self.data = data
        self._stages = Stages(config, data, lambda stage, f: None)

    # -- what a user reads ----------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.data.name

    @property
    def truth(self) -> Trajectory | None:
        return self.data.truth

    @property
    def frame(self):
        self.gnss()  # the frame may come from the first fix
        return self.data.frame

    @property
    def footprints(self) -> list:
        return self.data.footprints

    @property
    def has_lidar(self) -> bool:
        return self.data.has_lidar

    @property
    def satellites_csv(self):
        """The simulator's per-signal truth (``satellites.csv``), or None for real data."""
        return self.data.satellites_csv

    def gnss(self):
        """The GNSS events and the observables they index (``navigation.sources.GnssInputs``)."""
        return self._stages.gnss()

    def platform(self):
        return self.data.platform(self.gnss().systems)

    def snapshot(self, method: str = "wls") -> Trajectory:
        """A snapshot solution ('ls', 'wls' or 'dgnss'), one epoch at a time."""
        from .config import Method

        return self._stages.snapshot(Method(method))

    # -- streams --------------------------------------------------------------------------------
    def events(self, lidar: bool = True, imu: bool = True, t_end_s: float | None = None) -> Iterator[Event]:
        """Every event of the data set in time order (GNSS epochs, LiDAR frames with their points,
        IMU samples), as a live system would receive them; ``t_end_s`` stops there."""
        d = self.data
        return replay(self.gnss().events, d.lidar_events() if (lidar and d.has_lidar) else None,
                      d.imu() if imu else None, t_end_s)

    def recorded_lidar(self) -> RecordedLidar | None:
        """The LiDAR pass recorded once and cached (odometry, walls, scans): a faster stand-in for
        :class:`LiveLidar` when the same data are run many times. It keeps the state of the replay
        (which frames have arrived), so each navigator takes its own, with its own
        :meth:`recorded_events`."""
        if not self.has_lidar:
            return None
        return RecordedLidar(self._stages.recording(), self.data.T_body_lidar, self.config.fusion.odometry)

    def recorded_events(self, lidar: RecordedLidar | None, imu: bool = True) -> Iterator[Event]:
        return replay(self.gnss().events, lidar.events() if lidar is not None else None,
                      self.data.imu() if imu else None)


def config_path(name: str) -> Path:
    """A configuration shipped with the package (e.g. ``'run_short_test.yaml'``)."""
    return CONFIG_DIR / name


def load_dataset(config: str | Path | RunConfig | None = None) -> LoadedDataset:
    """Load the data set of a run configuration (a path, a loaded ``RunConfig``, or None for the
    built-in urban canyon); a simulated one is simulated once and cached."""
    cfg = config if isinstance(config, RunConfig) else load_run_config(config)
    return LoadedDataset(cfg, _load_dataset(cfg))


def navigator_settings(ds: LoadedDataset, kind: str = "fusion") -> NavigatorSettings:
    """The settings of the ``'gnss'`` (``fgo_fixed_lag``), ``'city'`` (``fgo_city_fixed_lag``: the
    city model's decisions, no LiDAR) or ``'fusion'`` (``fusion_fixed_lag``) navigator from the
    data set's configuration."""
    if kind not in ("gnss", "city", "fusion"):
        raise ValueError(f"kind must be 'gnss', 'city' or 'fusion', not {kind!r}")
    return ds._stages.navigator_settings({"gnss": "fgo"}.get(kind, kind))


def navigator(ds: LoadedDataset, kind: str = "fusion", settings: NavigatorSettings | None = None,
              lidar=None) -> Navigator:
    """A causal navigator for the data set's platform and city model. ``lidar``: a
    :class:`LiveLidar` (default, computing everything from the frames it is pushed), the data
    set's :meth:`~LoadedDataset.recorded_lidar`, or False for none."""
    s = settings or navigator_settings(ds, kind)
    if lidar is False or kind == "city":
        lidar = None
    elif lidar is None and ds.has_lidar and (kind == "fusion" or s.lidar_nlos):
        f = ds.config.fusion
        # the GNSS navigator needs walls only: no odometry, no scans
        lidar = LiveLidar(ds.data.T_body_lidar, f.odometry, LidarProducts(walls=s.lidar_nlos, scan=kind == "fusion"),
                          f.features, odometry=kind == "fusion")
    name = {"fusion": "fusion_fixed_lag", "city": "fgo_city_fixed_lag"}.get(kind, "fgo_fixed_lag")
    return Navigator(s, ds.platform(), ds.footprints, lidar, name)


def ukf(ds: LoadedDataset, lidar=None) -> UkfNavigator:
    """The reference UKF on the fusion navigator's front end (push the same events)."""
    front = navigator_settings(ds, "fusion")
    if lidar is None and ds.has_lidar:
        f = ds.config.fusion
        lidar = LiveLidar(ds.data.T_body_lidar, f.odometry, LidarProducts(walls=front.lidar_nlos, scan=True),
                          f.features)
    return UkfNavigator(ds._stages.ukf_settings(), front, ds.platform(), ds.footprints, lidar)


def solve_batch(nav: Navigator, passes: int | None = None, redecide: bool = True, rematch: bool | None = None,
                settings: NavigatorSettings | None = None) -> Trajectory:
    """The offline batch on what a navigator's front end produced (it looks ahead). ``passes``:
    rounds re-deciding NLOS (and, for the fusion, re-matching) at the smoothed poses (default: the
    navigator's ``graph.batch_passes`` / ``fusion.batch_passes``); ``settings``: other noise models
    or kernels for the same records."""
    fusion = nav.matcher is not None
    b = OfflineBatch(nav, "fusion_batch" if fusion else "fgo_batch", settings)
    ss = settings or nav.s
    p = passes if passes is not None else (ss.fusion.batch_passes if fusion else ss.graph.batch_passes)
    return b.solve(nav.footprints, passes=p if nav.lidar is not None or fusion else 0, redecide=redecide,
                   rematch=fusion if rematch is None else rematch)


def evaluate(estimate: Trajectory, truth: Trajectory, max_dt_s: float | None = None,
             fixes_only: bool = False) -> ErrorStats:
    """Errors of a trajectory against ground truth (horizontal/vertical mean, RMS, p95, ...).
    ``fixes_only=True`` counts as a run's ``metrics.json`` does: the states a navigator predicted
    through an outage (no measurement) count as no solution."""
    return _evaluate(estimate, truth, max_dt_s, fixes_only)


def run(config: str | Path | RunConfig | None = None, out_dir: str | Path = "runs/run", progress=None):
    """``pgnss run`` as a function: every configured method, evaluated, written to ``out_dir``."""
    from .pipeline.run import RunPipeline

    cfg = config if isinstance(config, RunConfig) else load_run_config(config)
    return RunPipeline(cfg, out_dir, progress).run()


__all__ = ["LoadedDataset", "config_path", "load_dataset", "navigator_settings", "navigator", "ukf",
           "solve_batch", "evaluate", "run", "Trajectory", "NavigatorSettings"]
