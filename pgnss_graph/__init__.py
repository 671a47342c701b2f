"""pgnss_graph: perception-aided GNSS positioning in urban canyons.

The public API (what notebooks, scripts and the CLI use; see :mod:`pgnss_graph.api`)::

    import pgnss_graph as pg

    ds = pg.load_dataset(pg.config_path("run_short_test.yaml"))  # a data set, with its events
    nav = pg.navigator(ds, "fusion")                              # the causal streaming navigator
    for event in ds.events():
        for est in nav.push(event):                               # zero-delay, then lag-smoothed
            ...
    online, batch = nav.trajectory(), pg.solve_batch(nav)         # pg.Trajectory both
    pg.evaluate(online, ds.truth)

Layout (one concept per sub-package; a newcomer finds the code that decides NLOS in
``navigation/nlos.py``, the double-difference factor in ``factors/double_difference.py``):

- ``gnss/``         RINEX reading, broadcast ephemerides, atmosphere, snapshot solvers
- ``sensors/``      the IMU stream;  ``datasets/``: bag, KITTI and PCD readers
- ``lidar/``        KISS-ICP odometry, surface/edge features;  ``perception/``: LiDAR walls, top edges
- ``citymodel/``    city models, ray casting, scan-to-model matching, match covariance
- ``factors/``      one module per factor;  ``estimators/``: graph (batch, fixed-lag), UKF
- ``navigation/``   the causal navigator: events, front end (NLOS, matches, odometry), smoother
- ``pipeline/``     ``pgnss run``: data set, stages, run folder;  ``evaluation/``: errors, plots
- ``sim/``          the simulator;  ``frames``: the one module that owns frame conversions
- ``cli``           the ``pgnss`` command line, a thin layer over this API

Importing the package is light: the API loads GTSAM and Open3D on first use.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_API = {
    "load_dataset": "api", "config_path": "api", "navigator": "api", "navigator_settings": "api",
    "ukf": "api", "solve_batch": "api", "evaluate": "api", "run": "api", "LoadedDataset": "api",
    "Trajectory": "trajectory", "Platform": "platform", "NavigatorSettings": "navigation.settings",
    "Navigator": "navigation.navigator", "NavEstimate": "navigation.navigator",
    "UkfNavigator": "navigation.ukf", "GnssEvent": "navigation.events", "LidarEvent": "navigation.events",
    "ImuEvent": "navigation.events", "ErrorStats": "evaluation.metrics", "RunConfig": "config",
    "load_run_config": "config", "read_trajectory": "evaluation.trajectory_io",
    "load_sweep": "sweep", "run_sweep": "sweep",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        return getattr(importlib.import_module(f".{_API[name]}", __name__), name)
    raise AttributeError(f"module 'pgnss_graph' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
