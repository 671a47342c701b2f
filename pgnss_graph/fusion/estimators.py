"""The fusion methods: GNSS (LiDAR-corrected pseudoranges or double differences, Doppler) +
LiDAR odometry + city-model priors, with NLOS elimination by ray casting, in one graph.

``fusion_batch`` (offline) alternates between solving the whole sequence and re-deciding what
depends on the estimate: the city-model matches (ICP from the current poses) and the satellites
the model hides from the current antenna positions. The first solve has GNSS and odometry only;
``passes`` rounds follow (the matches settle within 3-5 on the built-in canyon).

``fusion_fixed_lag`` (online) streams the epochs through the same
:class:`~pgnss_graph.estimators.fixed_lag.FixedLagEstimator` as ``fgo_fixed_lag``: for each epoch,
the pose is predicted from the last estimate and the LiDAR odometry, the satellites hidden from
that predicted antenna are dropped, the scan is matched from that prediction, and the epoch goes
in with its odometry factor and prior. Nothing looks ahead.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

import gtsam
import numpy as np

from ..errors import SolverError
from ..estimators.batch import solve_batch
from ..estimators.fixed_lag import FixedLagEstimator
from ..estimators.gnss_graph import GnssGraphBuilder, initial_guesses
from ..estimators.result import TrajectoryEstimate
from ..estimators.settings import GraphSettings
from ..factors.geometry import ecef_T_enu
from ..frames import EnuFrame
from ..gnss.epochs import GnssEpoch, correct_epoch
from .frontend import LidarFrontEnd, PriorMatch


class NlosGate:
    """Per-record NLOS handling for the fusion: perception corrections, then ray casting.

    Parameters
    ----------
    epochs : uncorrected epochs (pseudorange or single-difference form)
    excess_m, extra_var_m2 : per-record LiDAR (perception) corrections, indexed like the code
        observables (zeros: none); inf variance = excluded
    mode : 'none' (no ray casting), 'uncorrected' (drop model-blocked signals the perception did
        not correct), 'all' (drop every model-blocked signal)
    """

    def __init__(self, epochs: list[GnssEpoch], excess_m: np.ndarray | None, extra_var_m2: np.ndarray | None,
                 fe: LidarFrontEnd, frame: EnuFrame, mode: str = "uncorrected") -> None:
        n = 1 + max((int(e.rec_index.max()) for e in epochs if e.n), default=0)
        self.base = epochs
        self.excess = np.zeros(n) if excess_m is None else np.asarray(excess_m, float)
        self.var = np.zeros(n) if extra_var_m2 is None else np.asarray(extra_var_m2, float)
        self.fe = fe
        self.frame = frame
        self.mode = mode
        self.blocked_rec = np.zeros(self.excess.size, bool)  # the latest ray-cast decision per record
        self.evaluated_rec = np.zeros(self.excess.size, bool)

    def epoch_at(self, k: int, antenna_ecef_m: np.ndarray | None) -> GnssEpoch:
        e = self.base[k]
        ex = self.excess[e.rec_index]
        var = self.var[e.rec_index].copy()
        if self.mode != "none" and antenna_ecef_m is not None and np.isfinite(antenna_ecef_m).all():
            b = self.fe.blocked(e, antenna_ecef_m, self.frame)
            self.blocked_rec[e.rec_index] = b
            self.evaluated_rec[e.rec_index] = True
            drop = b if self.mode == "all" else b & (ex == 0.0)
            var[drop] = np.inf
        return correct_epoch(e, ex, var)

    def epochs_at(self, antenna_ecef_m: np.ndarray | None) -> list[GnssEpoch]:
        return [self.epoch_at(k, None if antenna_ecef_m is None else antenna_ecef_m[k])
                for k in range(len(self.base))]


def _extra_factory(fe: LidarFrontEnd, priors: dict[int, PriorMatch]) -> Callable[[int], gtsam.NonlinearFactorGraph]:
    def extra(k: int) -> gtsam.NonlinearFactorGraph:
        g = gtsam.NonlinearFactorGraph()
        f = fe.odometry_factor(k)
        if f is not None:
            g.add(f)
        pm = priors.get(k)
        if pm is not None and pm.ok:
            g.add(fe.prior_factor(pm))
        return g
    return extra


def _pose_of(est: TrajectoryEstimate, k: int) -> gtsam.Pose3:
    from scipy.spatial.transform import Rotation

    return gtsam.Pose3(gtsam.Rot3(Rotation.from_quat(est.quat_xyzw[k]).as_matrix()),
                       gtsam.Point3(*est.pos_enu_m[k]))


def solve_fusion_batch(gate: NlosGate, fe: LidarFrontEnd, settings: GraphSettings, frame: EnuFrame,
                       lever_arm_m: np.ndarray, systems: list[str], passes: int = 5,
                       method: str = "fusion_batch", progress=None,
                       initial: TrajectoryEstimate | None = None, imu=None, imu_noise=None
                       ) -> tuple[TrajectoryEstimate, dict[int, PriorMatch]]:
    """Full-batch fusion; returns the estimate (with marginals if configured) and the final matches.

    ``initial``: the trajectory the first matching round starts from, normally the forward
    (fixed-lag) pass, as offline smoothers are initialised by their filter: from a GNSS-and-
    odometry-only solve, ICP falls into wrong minima wherever that solve is metres off, and no
    later round recovers the priors there. None runs that forward pass here.
    """
    t0 = time.perf_counter()
    quick = settings.model_copy(update={"marginals": False})
    priors: dict[int, PriorMatch] = {}
    if initial is None:
        initial, _ = run_fusion_fixed_lag(NlosGate(gate.base, gate.excess, gate.var, fe, frame, gate.mode),
                                          fe, settings, frame, lever_arm_m, systems, imu=imu, imu_noise=imu_noise)
    est = initial
    n = len(gate.base)
    for p in range(passes):
        priors = {}
        for k in range(n):
            pm = fe.match(k, _pose_of(est, k))
            if pm is not None:
                priors[k] = pm
        if progress is not None:
            progress((p + 1) / (passes + 1))
        last = p == passes - 1
        est = solve_batch(gate.epochs_at(est.antenna_ecef_m), settings if last else quick, frame,
                          lever_arm_m, systems, method, extra=_extra_factory(fe, priors), initial=est,
                          imu=imu, imu_noise=imu_noise)
    est.runtime_s = time.perf_counter() - t0
    est.info["passes"] = passes
    est.info["n_priors"] = int(sum(pm.ok for pm in priors.values()))
    return est, priors


def run_fusion_fixed_lag(gate: NlosGate, fe: LidarFrontEnd, settings: GraphSettings, frame: EnuFrame,
                         lever_arm_m: np.ndarray, systems: list[str], method: str = "fusion_fixed_lag",
                         progress=None, search_m: float = 12.0, lost_after: int = 5, imu=None,
                         imu_noise=None) -> tuple[TrajectoryEstimate, dict[int, PriorMatch]]:
    """Online fusion through the fixed-lag smoother; the estimate carries its zero-delay output
    in ``info['filter']``. When no city-model prior was accepted in the last ``lost_after``
    epochs (start-up, or lost), matching searches a ``search_m`` radius around the prediction."""
    n = len(gate.base)
    if n == 0:
        raise SolverError("no GNSS epochs to solve")
    est = FixedLagEstimator(settings, frame, lever_arm_m, systems, imu, imu_noise)
    builder = GnssGraphBuilder(settings, frame, lever_arm_m, systems)
    T_ecef_enu = ecef_T_enu(frame)
    lever = np.asarray(lever_arm_m, float)
    priors: dict[int, PriorMatch] = {}
    t_prev = None
    last_prior = -10**9
    for k in range(n):
        t0 = time.perf_counter()
        ep0 = gate.base[k]
        if est.last is None:
            guess = initial_guesses([ep0], builder)[0].pose
        else:
            rel = fe.odometry(k)
            if rel is not None and rel.k_prev == est.last.k:
                guess = est.last.pose.compose(rel.T_prev_curr)
            else:
                guess = est.predict_pose(ep0.t_s - t_prev)
        ant = np.asarray(T_ecef_enu.transformFrom(guess.transformFrom(lever)))
        ep = gate.epoch_at(k, ant if est.last is not None else None)
        g = gtsam.NonlinearFactorGraph()
        f = fe.odometry_factor(k)
        if f is not None and est.last is not None and fe.odometry(k).k_prev == est.last.k:
            g.add(f)
        lost = k - last_prior > lost_after
        pm = fe.match(k, guess, search_m if lost else 0.0) if est.last is not None else None
        if pm is not None:
            priors[k] = pm
            if pm.ok:
                g.add(fe.prior_factor(pm))
                last_prior = k
        front_s = time.perf_counter() - t0
        out = est.process(ep, g, pose_guess=guess if est.last is not None else None)
        # the latency of the epoch includes its LiDAR front end (matching, ray casting)
        est.history[-1] = dataclasses.replace(out, latency_s=out.latency_s + front_s)
        t_prev = ep0.t_s
        if progress is not None:
            progress((k + 1) / n)
    traj = est.trajectory(frame, lever_arm_m, method)
    traj.info["filter"] = est.trajectory(frame, lever_arm_m, method + "_filter", smoothed=False)
    traj.info["n_priors"] = int(sum(pm.ok for pm in priors.values()))
    return traj, priors


__all__ = ["NlosGate", "solve_fusion_batch", "run_fusion_fixed_lag"]
