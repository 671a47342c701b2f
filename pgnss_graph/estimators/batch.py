"""Offline full-batch Levenberg-Marquardt over the whole sequence, with marginal covariances."""

from __future__ import annotations

import logging
import time
from typing import Callable

import gtsam
import numpy as np

from ..errors import SolverError, one_line
from ..factors import keys as K
from ..frames import EnuFrame
from ..gnss.epochs import GnssEpoch
from .gnss_graph import GnssGraphBuilder, StateGuess, clock_jumps, initial_guesses
from ..trajectory import Trajectory
from .settings import GraphSettings, PseudorangeMode

log = logging.getLogger("pgnss_graph.batch")


def build_batch_graph(epochs: list[GnssEpoch], builder: GnssGraphBuilder,
                      extra: Callable[[int], gtsam.NonlinearFactorGraph] | None = None,
                      initial: Trajectory | None = None
                      ) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The whole problem: all states, measurement, motion and prior factors, initial values.

    ``extra(k)`` may return more factors for epoch k (LiDAR odometry, city-model priors, ...).
    ``initial``: a trajectory (one row per epoch) whose poses and velocities replace the
    snapshot-based initial values where it has them (a previous pass, the forward filter):
    from snapshot fixes hundreds of metres off, LM can settle in a wrong minimum (a flipped
    heading) that the LiDAR factors then hold.
    """
    guesses = initial_guesses(epochs, builder)
    if initial is not None and len(initial) == len(epochs):
        guesses = [_guess_from(g, initial, k) for k, g in enumerate(guesses)]
    jumps = clock_jumps(epochs, builder.systems, builder.s.clock_jump_threshold_s)
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    for k, ep in enumerate(epochs):
        values.insert(builder.values(k, guesses[k]))
        sd_vals, _ = builder.sd_clock_values(ep, k, guesses[k])
        values.insert(sd_vals)
        prev = None if (k == 0 or jumps[k]) else (k - 1, epochs[k - 1].t_s)
        graph.push_back(builder.measurement_factors(ep, k, guesses[k], prev))
        graph.push_back(builder.weak_clock_priors(k, guesses[k]))
        if k == 0:
            graph.push_back(builder.prior_factors(0, guesses[0]))
        else:
            graph.push_back(builder.motion_factors(k - 1, k, ep.t_s - epochs[k - 1].t_s, epochs[k - 1].t_s,
                                                   outage=ep.n == 0))
            values.insert(builder.motion_values(k - 1))
            if jumps[k]:
                graph.push_back(builder.clock_anchor_factors(k, guesses[k]))
            elif k >= 2 and not jumps[k - 1]:
                graph.push_back(builder.clock_factors(
                    (k - 2, k - 1, k), (epochs[k - 2].t_s, epochs[k - 1].t_s, ep.t_s),
                    (guesses[k - 2].clocks_s, guesses[k - 1].clocks_s, guesses[k].clocks_s)))
        if extra is not None:
            graph.push_back(extra(k))
    return graph, values


def _guess_from(g: StateGuess, est: Trajectory, k: int) -> StateGuess:
    if not est.available[k] or not np.isfinite(est.quat_xyzw[k]).all():
        return g
    q = est.quat_xyzw[k]
    pose = gtsam.Pose3(gtsam.Rot3.Quaternion(q[3], q[0], q[1], q[2]), gtsam.Point3(*est.body_enu_m[k]))
    vel = est.vel_enu_m_s[k] if np.isfinite(est.vel_enu_m_s[k]).all() else g.vel_enu
    return StateGuess(pose, np.array(vel, float), g.clocks_s, g.drift_s_s)


def true_times(epochs: list[GnssEpoch], clocks: dict[str, np.ndarray], settings: GraphSettings) -> np.ndarray:
    """(n,) GPS time of each state: with undifferenced pseudoranges the state's time is the
    receiver's, so true time = nominal tag - receiver clock; with single differences the clocks
    are differences, and the nominal time stands."""
    t = np.array([e.t_s for e in epochs], float)
    if settings.pseudorange_mode == PseudorangeMode.UNDIFFERENCED and clocks:
        c = next(iter(clocks.values()))
        t = t - np.where(np.isfinite(c), c, 0.0)
    return t


def solve_batch(epochs: list[GnssEpoch], settings: GraphSettings, frame: EnuFrame,
                lever_arm_m: np.ndarray, systems: list[str], method: str = "fgo_batch",
                extra: Callable[[int], gtsam.NonlinearFactorGraph] | None = None,
                initial: Trajectory | None = None, imu=None, imu_noise=None) -> Trajectory:
    """Solve the whole sequence at once.

    Raises
    ------
    SolverError
        no epochs, or the optimiser produced a non-finite or indeterminate solution.
    """
    if not epochs:
        raise SolverError("no GNSS epochs to solve")
    t0 = time.perf_counter()
    builder = GnssGraphBuilder(settings, frame, lever_arm_m, systems, imu, imu_noise)
    graph, values = build_batch_graph(epochs, builder, extra, initial)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(settings.batch_max_iterations)
    params.setRelativeErrorTol(1e-5)
    params.setAbsoluteErrorTol(1e-5)
    try:
        opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
        result = opt.optimize()
    except RuntimeError as exc:
        raise SolverError(f"batch optimisation failed: {one_line(exc)}") from None
    err = graph.error(result)
    if not np.isfinite(err):
        raise SolverError("batch optimisation diverged (non-finite error)")
    n = len(epochs)
    poses = [result.atPose3(K.X(k)) for k in range(n)]
    vels = np.array([result.atPoint3(K.V(k)) for k in range(n)])
    clocks = {s: np.array([result.atDouble(K.C(s, k)) for k in range(n)]) for s in systems}
    cov = None
    if settings.marginals:
        cov = np.full((n, 3, 3), np.nan)
        try:
            marg = gtsam.Marginals(graph, result)
            for k in range(n):
                c = marg.marginalCovariance(K.X(k))  # tangent [rot, trans(body)]
                r = poses[k].rotation().matrix()
                cov[k] = r @ c[3:, 3:] @ r.T
        except RuntimeError as exc:
            log.warning("marginal covariances unavailable: %s", exc)
    est = Trajectory.from_poses(true_times(epochs, clocks, settings), poses, vels, clocks, frame,
                                lever_arm_m, cov, method=method)
    est.n_sat = np.array([e.n for e in epochs], int)
    est.runtime_s = time.perf_counter() - t0
    est.info = {"iterations": opt.iterations(), "final_error": float(err), "n_factors": graph.size(),
                "n_variables": result.size()}
    return est
