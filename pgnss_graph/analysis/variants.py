"""Estimator variants on one data set: a navigator re-run with other settings on the same
events (lag sweep, robust kernels online), and offline batch re-solves of a navigator's records
with other kernels.

- **Navigator re-runs** (:func:`navigator_variant`, :func:`lag_sweep`,
  :func:`online_kernel_ablation`): the navigator is causal, so a setting that changes its
  estimates also changes its predictions and hence its NLOS decisions; every variant is
  therefore the whole navigator run again over the same events (``ds.recorded_events``: the
  cached LiDAR pass, a second or so per run of the GNSS navigator on the short drive). A
  ``make(settings) -> Navigator`` callable builds each one (:func:`navigator_factory` for a
  loaded data set: a fresh ``ds.recorded_lidar()`` per navigator, since a replayed LiDAR keeps
  the state of the frames it has been pushed; the events themselves can be shared).
- **Batch re-solves** (:func:`batch_variant`, :func:`kernel_ablation`): ``OfflineBatch`` on a
  navigator's records with other settings. ``passes=None`` is exactly ``pg.solve_batch(nav)``
  with the variant's settings in place of the navigator's (its configured rounds of re-deciding,
  and for the fusion re-matching, at the smoothed poses: ``graph.batch_passes`` /
  ``fusion.batch_passes``). ``passes=0`` solves the records as the navigator made them (its
  decisions and city-model matches, nothing re-decided): the kernel alone changes. ``passes=1``
  first re-decides the NLOS at the navigator's smoothed poses (the same decisions for every
  kernel, since they are made before the solve). A batch looks ahead: it is the lag -> infinity
  end of the sweep, not something a live system has.

Errors are against the data set's truth (``ErrorStats``, metres).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..evaluation.metrics import ErrorStats, MatchedErrors, error_stats, match
from ..trajectory import Trajectory
from .comparison import latency_summary
from .tables import format_value, markdown_table

#: Kernels of the robust-kernel ablation: (kernel, k); k is on the whitened error (sigmas; for
#: DCS GTSAM's Phi, a threshold on the squared whitened error).
ABLATION_KERNELS: tuple[tuple[str, float], ...] = (
    ("none", 1.0), ("huber", 1.345), ("huber", 3.0), ("cauchy", 1.0), ("cauchy", 2.0), ("cauchy", 4.0),
    ("dcs", 1.0), ("dcs", 4.0))

#: The robust kernels a variant can change: settings block and field of ``NavigatorSettings``.
KERNEL_FACTORS: dict[str, tuple[str, str]] = {
    "pseudorange_robust": ("graph", "pseudorange_robust"),  # pseudoranges (single differences in DD mode)
    "doppler_robust": ("graph", "doppler_robust"),
    "prior_robust": ("fusion", "prior_robust"),  # the city-model position priors
}


def kernel_label(kernel, k: float) -> str:
    """'none' or '<kernel> k=<k>' (``kernel``: a name or a ``factors.robust.Kernel``)."""
    name = str(getattr(kernel, "value", kernel))
    return "none" if name == "none" else f"{name} k={k:g}"


def with_kernel(settings, factor: str, kernel, k: float):
    """A copy of navigator settings with one robust kernel changed.

    Parameters
    ----------
    settings : ``NavigatorSettings`` (``pg.navigator_settings(ds, kind)``)
    factor : a key of :data:`KERNEL_FACTORS`
    kernel, k : the kernel (a ``factors.robust.Kernel`` name) and its parameter
    """
    from ..estimators.settings import RobustSettings

    if factor not in KERNEL_FACTORS:
        raise ValueError(f"factor must be one of {sorted(KERNEL_FACTORS)}, got {factor!r}")
    block, field = KERNEL_FACTORS[factor]
    sub = getattr(settings, block).model_copy(update={field: RobustSettings(kernel=kernel, k=float(k))})
    return settings.model_copy(update={block: sub})


def with_lag(settings, lag_s: float):
    """A copy of navigator settings with another fixed-lag window ``graph.lag_s`` (s)."""
    return settings.model_copy(update={"graph": settings.graph.model_copy(update={"lag_s": float(lag_s)})})


def navigator_factory(ds, kind: str = "gnss") -> Callable:
    """``make(settings) -> Navigator`` for a loaded data set: ``pg.navigator(ds, kind, settings,
    lidar=ds.recorded_lidar())``, a fresh replayed LiDAR each time (feed it
    ``ds.recorded_events(...)``; without a LiDAR, no LiDAR)."""
    from ..api import navigator

    def make(settings):
        return navigator(ds, kind, settings=settings, lidar=ds.recorded_lidar())

    return make


@dataclass
class Variant:
    """One estimator run or solve of a sweep or an ablation.

    Attributes
    ----------
    label : row label;  settings : the ``NavigatorSettings`` it ran with
    trajectory : the output (a navigator's lag-smoothed one, or the batch solution)
    filter_trajectory : a navigator's zero-delay output (None for a batch)
    stats, filter_stats : ``ErrorStats`` against the truth (None without truth / filter output)
    errors : ``MatchedErrors`` of ``trajectory`` (None without truth)
    navigator : the navigator that ran (None for a batch)
    """

    label: str
    settings: object
    trajectory: Trajectory
    filter_trajectory: Trajectory | None = None
    stats: ErrorStats | None = None
    errors: MatchedErrors | None = None
    filter_stats: ErrorStats | None = None
    navigator: object | None = None

    @property
    def latency(self) -> dict[str, float]:
        """``latency_summary`` of the zero-delay output (a navigator) or of the trajectory (NaN
        for a batch)."""
        return latency_summary(self.filter_trajectory if self.filter_trajectory is not None else self.trajectory)

    @property
    def runtime_s(self) -> float:
        return float(self.trajectory.runtime_s)


def evaluated_variant(label: str, settings, trajectory: Trajectory, truth: Trajectory | None,
                      filter_trajectory: Trajectory | None = None, navigator=None) -> Variant:
    """A :class:`Variant` with its errors against ``truth`` (None: no errors)."""
    v = Variant(label, settings, trajectory, filter_trajectory, navigator=navigator)
    if truth is not None:
        v.errors = match(trajectory, truth)
        v.stats = error_stats(v.errors)
        if filter_trajectory is not None:
            v.filter_stats = error_stats(match(filter_trajectory, truth))
    return v


def navigator_variant(make: Callable, settings, events, label: str, truth: Trajectory | None = None) -> Variant:
    """The navigator ``make(settings)`` run over ``events`` (a list: it is replayed as is).

    Returns
    -------
    Variant
        the lag-smoothed trajectory, the zero-delay one as ``filter_trajectory``, the navigator
    """
    nav = make(settings)
    nav.run(events)
    return evaluated_variant(label, settings, nav.trajectory(smoothed=True), truth, nav.trajectory(), nav)


def batch_variant(nav, label: str, settings=None, passes: int | None = None, redecide: bool = True,
                  truth: Trajectory | None = None) -> Variant:
    """An offline batch solve of a navigator's records (``navigation.batch.OfflineBatch``).

    Parameters
    ----------
    nav : a navigator that has run
    label : row label (also the trajectory's name)
    settings : ``NavigatorSettings`` of the solve (None: the navigator's), e.g. other kernels
    passes : None: ``pg.solve_batch(nav)`` with ``settings`` in place of the navigator's (its
        configured rounds, re-matching included for the fusion); 0: one solve of the records as
        the navigator made them (its decisions and matches); n > 0: n rounds of re-deciding the
        NLOS at the current smoothed poses and solving (no re-matching)
    redecide : with ``passes`` > 0 or None, re-decide the NLOS (False: solve the same records)
    truth : for the errors
    """
    s = settings if settings is not None else nav.s
    if passes is None:
        from ..api import solve_batch

        tr = solve_batch(nav, redecide=redecide, settings=s)
        tr.source = label
    else:
        from ..navigation.batch import OfflineBatch

        tr = OfflineBatch(nav, label, settings=s).solve(nav.footprints, passes=passes, redecide=redecide)
    return evaluated_variant(label, s, tr, truth)


@dataclass
class LagSweep:
    """A navigator over window lengths ``graph.lag_s``, with the batch as the lag -> infinity end.

    Attributes
    ----------
    lags_s : (m,) the lags, seconds;  fixed_lag : one navigator :class:`Variant` per lag
    batch : the batch solve of the longest lag's records
    """

    lags_s: np.ndarray
    fixed_lag: list[Variant]
    batch: Variant

    def table(self) -> str:
        """Markdown: per lag, the smoothed (each state as it leaves the window) and the zero-delay
        (filter) horizontal errors, the per-epoch latency and the runtime; the batch last."""
        f = format_value
        rows = []
        for lag, v in zip(self.lags_s, self.fixed_lag):
            st, fs, la = v.stats, v.filter_stats, v.latency
            rows.append([f"{lag:g}", f(st.h_mean_m, "{:.2f}"), f(st.h_p95_m, "{:.2f}"), f(st.h_max_m, "{:.2f}"),
                         f(fs.h_mean_m if fs else None, "{:.2f}"), f(fs.h_p95_m if fs else None, "{:.2f}"),
                         f(la["p50_ms"], "{:.1f}"), f(la["p95_ms"], "{:.1f}"), f(v.runtime_s, "{:.2f}")])
        b = self.batch.stats
        rows.append(["batch (∞)", f(b.h_mean_m, "{:.2f}"), f(b.h_p95_m, "{:.2f}"), f(b.h_max_m, "{:.2f}"),
                     "–", "–", "–", "–", f(self.batch.runtime_s, "{:.2f}")])
        return markdown_table(["lag (s)", "H mean (m)", "H p95 (m)", "H max (m)", "filter H mean (m)",
                               "filter H p95 (m)", "latency p50 (ms)", "latency p95 (ms)", "runtime (s)"], rows)


def lag_sweep(make: Callable, settings, events, lags_s: Sequence[float], truth: Trajectory,
              batch_passes: int | None = 0, done: dict[float, Variant] | None = None) -> LagSweep:
    """The navigator over ``events`` once per ``graph.lag_s`` in ``lags_s``, nothing else changed,
    and the batch on the records of the longest lag's run.

    Parameters
    ----------
    make : ``make(settings) -> Navigator`` (:func:`navigator_factory`)
    settings : the base ``NavigatorSettings`` (each variant is ``with_lag(settings, lag)``)
    events : the events, a list (replayed once per lag)
    lags_s : window lengths, seconds
    truth : the truth (the table and the figure are errors against it)
    batch_passes : passes of the batch (0: the longest lag's records as decided, so that the
        batch is exactly the lag -> infinity limit of the same problem; 1: re-decided once at the
        smoothed poses; None: as ``pg.solve_batch``)
    done : lag -> a variant already run (e.g. the configured lag), not run again
    """
    if truth is None:
        raise ValueError("lag_sweep needs the truth")
    lags = np.asarray([float(x) for x in lags_s])
    done = done or {}
    fl = [done[lag] if lag in done
          else navigator_variant(make, with_lag(settings, lag), events, f"lag {lag:g} s", truth) for lag in lags]
    last = fl[int(np.argmax(lags))]
    b = batch_variant(last.navigator, "batch", last.settings, passes=batch_passes, truth=truth)
    return LagSweep(lags, fl, b)


def kernel_ablation(nav, kernels: Sequence[tuple[str, float]] = ABLATION_KERNELS,
                    factor: str = "pseudorange_robust", passes: int | None = None, truth: Trajectory | None = None
                    ) -> list[Variant]:
    """A navigator's records re-solved offline with each robust kernel on one factor type
    (:func:`batch_variant` with ``with_kernel(nav.s, factor, kernel, k)``).

    Parameters
    ----------
    nav : a navigator that has run
    kernels : (kernel name of ``factors.robust.Kernel``, k) per variant
    factor : a key of :data:`KERNEL_FACTORS` ('pseudorange_robust', 'doppler_robust',
        'prior_robust')
    passes : as in :func:`batch_variant` (None: as ``pg.solve_batch``; 0: the records as decided;
        1: re-decided once at the navigator's smoothed poses)
    """
    if factor not in KERNEL_FACTORS:
        raise ValueError(f"factor must be one of {sorted(KERNEL_FACTORS)}, got {factor!r}")
    return [batch_variant(nav, kernel_label(kn, k), with_kernel(nav.s, factor, kn, k), passes=passes, truth=truth)
            for kn, k in kernels]


def online_kernel_ablation(make: Callable, settings, events, kernels: Sequence[tuple[str, float]] = ABLATION_KERNELS,
                           factor: str = "pseudorange_robust", truth: Trajectory | None = None) -> list[Variant]:
    """The navigator re-run over ``events`` with each robust kernel on one factor type (its
    decisions follow its own predictions, so this is the kernel as a live system would see it)."""
    if factor not in KERNEL_FACTORS:
        raise ValueError(f"factor must be one of {sorted(KERNEL_FACTORS)}, got {factor!r}")
    return [navigator_variant(make, with_kernel(settings, factor, kn, k), events, kernel_label(kn, k), truth)
            for kn, k in kernels]


def max_difference_m(a: Trajectory, b: Trajectory) -> float:
    """Largest distance (m) between two trajectories' positions on the epochs both have
    (matched by GPS time to the millisecond); NaN without common epochs."""
    ta, tb = np.round(a.t_gps_s, 3), np.round(b.t_gps_s, 3)
    _, ia, ib = np.intersect1d(ta, tb, return_indices=True)
    ok = a.available[ia] & b.available[ib]
    if not np.any(ok):
        return float("nan")
    return float(np.max(np.linalg.norm(a.pos_ecef_m[ia][ok] - b.pos_ecef_m[ib][ok], axis=1)))


def variants_table(variants: Sequence[Variant], first: str = "variant") -> str:
    """Errors of variants (smoothed / batch output, and the zero-delay output where there is
    one), latency and runtime, markdown, in the given order."""
    f = format_value
    rows = []
    for v in variants:
        st, fs, la = v.stats, v.filter_stats, v.latency

        def get(k, s=st):
            return getattr(s, k) if s is not None else None

        rows.append([v.label, f(get("h_mean_m"), "{:.2f}"), f(get("h_rms_m"), "{:.2f}"), f(get("h_p95_m"), "{:.2f}"),
                     f(get("h_max_m"), "{:.2f}"), f(get("v_rms_m"), "{:.2f}"), f(get("availability"), "{:.1%}"),
                     f(get("h_mean_m", fs), "{:.2f}"), f(la["p95_ms"], "{:.1f}"), f(v.runtime_s, "{:.2f}")])
    return markdown_table([first, "H mean (m)", "H RMS (m)", "H p95 (m)", "H max (m)", "V RMS (m)", "availability",
                           "filter H mean (m)", "latency p95 (ms)", "runtime (s)"], rows)


__all__ = ["ABLATION_KERNELS", "KERNEL_FACTORS", "kernel_label", "with_kernel", "with_lag", "navigator_factory",
           "Variant", "evaluated_variant", "navigator_variant", "batch_variant", "LagSweep", "lag_sweep",
           "kernel_ablation", "online_kernel_ablation", "max_difference_m", "variants_table"]
