"""Online estimation: an iSAM2 fixed-lag smoother behind a streaming API.

``FixedLagEstimator.process(epoch)`` takes the next GNSS epoch (in time order, optionally with
extra factors for that epoch: LiDAR odometry, city-model priors, IMU), updates the smoother and
returns the current estimate of that epoch: what a live system would output at once. Each state
keeps being refined while it is in the window; its estimate when it leaves (``lag_s`` later, or
later when the caller holds the window: ``process(window_s=...)``) is the fixed-lag smoothed
one. ``pgnss run`` reports that as ``fgo_fixed_lag`` and the zero-delay output as
``fgo_fixed_lag_filter``. ``pgnss run`` replays a data set through this same object. Keys older
than the window are marginalised by
GTSAM's ``IncrementalFixedLagSmoother``; clock keys get their own relinearisation thresholds
(their values are seconds, far below the default threshold).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import gtsam
import numpy as np

from ..errors import SolverError, one_line
from ..factors import keys as K
from ..frames import EnuFrame
from ..gnss.epochs import GnssEpoch
from .gnss_graph import GnssGraphBuilder, StateGuess, initial_guesses
from ..trajectory import Trajectory
from .batch import true_times
from .settings import Factorization, GraphSettings


@dataclass
class EpochEstimate:
    """State k at time t_s; ``cov_antenna_enu_m2``: (3, 3) antenna position covariance (ENU) of
    the zero-delay output, when computed."""

    k: int
    t_s: float
    pose: gtsam.Pose3
    vel_enu: np.ndarray
    clocks_s: dict[str, float]
    drift_s_s: float
    latency_s: float
    cov_antenna_enu_m2: np.ndarray | None = None


class FixedLagEstimator:
    """Streaming GNSS (+ other factors) estimator over a sliding window of ``settings.lag_s``."""

    def __init__(self, settings: GraphSettings, frame: EnuFrame, lever_arm_m: np.ndarray,
                 systems: list[str], imu=None, imu_noise=None, covariance: bool = False) -> None:
        self.s = settings
        self.covariance = covariance
        self.builder = GnssGraphBuilder(settings, frame, lever_arm_m, systems, imu, imu_noise)
        params = gtsam.ISAM2Params()
        thr = gtsam.ISAM2ThresholdMap()
        thr.insert(("x", np.full(6, 0.05)))
        thr.insert(("v", np.full(3, 0.05)))
        thr.insert(("i", np.full(6, 1.0)))
        for ch in ("g", "b", "e", "j", "h", "k", "f", "q"):
            thr.insert((ch, np.array([1e-9])))
        params.setRelinearizeThreshold(thr)
        params.relinearizeSkip = 1
        # QR unless told otherwise (``Factorization``: Cholesky fails on the clocks' conditioning)
        params.setFactorization("CHOLESKY" if settings.factorization == Factorization.CHOLESKY else "QR")
        self.smoother = gtsam.IncrementalFixedLagSmoother(settings.lag_s, params)
        self._lag_s = float(settings.lag_s)  # the window of the last update (process(window_s=...))
        self.k = -1
        self.last: EpochEstimate | None = None
        self._last_t: float | None = None
        self._clock_chain: list[tuple[int, float, dict[str, float]]] = []
        self.history: list[EpochEstimate] = []  # the estimate of each epoch right after it came
        self.smoothed: dict[int, EpochEstimate] = {}  # ... and once it left the window (lag_s later)
        self._window: list[tuple[int, float]] = []
        self.left: list[EpochEstimate] = []  # states that left the window at the last update

    def predict_pose(self, dt_s: float) -> gtsam.Pose3 | None:
        """Constant-velocity prediction of the pose ``dt_s`` after the last epoch (None before the first)."""
        if self.last is None:
            return None
        p = self.last.pose.translation() + self.last.vel_enu * dt_s
        return gtsam.Pose3(self.last.pose.rotation(), gtsam.Point3(*p))

    def _guess(self, ep: GnssEpoch, dt: float) -> tuple[StateGuess, bool]:
        """Prediction from the last estimate; a clock jump seen in the snapshot resets the clock."""
        prev = StateGuess(self.last.pose, self.last.vel_enu, dict(self.last.clocks_s), self.last.drift_s_s)
        g = self.builder.predict(prev, dt)
        jump = False
        for sy, c in ep.spp_clock_s.items():
            if sy in g.clocks_s and np.isfinite(c) and abs(c - g.clocks_s[sy]) > self.s.clock_jump_threshold_s:
                jump = True
        if jump:
            g.clocks_s = {sy: (ep.spp_clock_s.get(sy) if np.isfinite(ep.spp_clock_s.get(sy, np.nan))
                               else g.clocks_s[sy]) for sy in g.clocks_s}
        return g, jump

    def process(self, ep: GnssEpoch, extra: gtsam.NonlinearFactorGraph | None = None,
                pose_guess: gtsam.Pose3 | None = None, window_s: float | None = None) -> EpochEstimate:
        """Add the next epoch; returns the smoother's estimate of it after the update.

        ``pose_guess`` replaces the constant-velocity prediction of the new pose (for example the
        last pose composed with the LiDAR odometry). ``window_s``: this update's window when
        longer than ``lag_s`` (states within it of the newest stay; a navigator holding its
        states until its first absolute match, ``NavigatorOptions.hold_until_match_s``)."""
        t0 = time.perf_counter()
        b = self.builder
        lag = self.s.lag_s if window_s is None else max(float(window_s), self.s.lag_s)
        if lag != self._lag_s:
            self.smoother.setSmootherLag(lag)
            self._lag_s = lag
        self.k += 1
        k = self.k
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        jump = False
        if k == 0:
            guess = initial_guesses([ep], b)[0]
            if pose_guess is not None:
                guess.pose = pose_guess
            graph.push_back(b.prior_factors(0, guess))
        else:
            dt = ep.t_s - self._last_t
            if dt <= 0:
                raise SolverError(f"epochs must come in time order (t={ep.t_s} after {self._last_t})")
            guess, jump = self._guess(ep, dt)
            if pose_guess is not None:
                guess.pose = pose_guess
            graph.push_back(b.motion_factors(k - 1, k, dt, self._last_t, outage=ep.n == 0))
            values.insert(b.motion_values(k - 1))
            if self._clock_chain and self._clock_chain[0][1] <= ep.t_s - lag:
                self._clock_chain = self._clock_chain[-1:]  # its first state leaves the window now
            if jump:
                graph.push_back(b.clock_anchor_factors(k, guess))
                self._clock_chain = []
            elif len(self._clock_chain) == 2:
                (k0, t0_, c0), (k1, t1_, c1) = self._clock_chain
                graph.push_back(b.clock_factors((k0, k1, k), (t0_, t1_, ep.t_s), (c0, c1, guess.clocks_s)))
        values.insert(b.values(k, guess))
        sd_vals, _ = b.sd_clock_values(ep, k, guess)
        values.insert(sd_vals)
        prev = None if (k == 0 or jump) else (k - 1, self._last_t)
        graph.push_back(b.measurement_factors(ep, k, guess, prev))
        graph.push_back(b.weak_clock_priors(k, guess))
        if extra is not None:
            graph.push_back(extra)
        stamps = {key: ep.t_s for key in values.keys()}
        if k > 0 and self._last_t <= ep.t_s - lag:
            # an interval longer than the window (an outage not bridged by predicted states): the
            # previous state must stay until this one joins it, or iSAM2 drops the keys the new
            # motion and Doppler factors need
            for key in self._state_keys(k - 1):
                stamps[key] = ep.t_s
        try:
            self.smoother.update(graph, values, stamps)
            for _ in range(self.s.isam2_iterations - 1):
                self.smoother.update()
            est = self.smoother.calculateEstimate()
        except RuntimeError as exc:
            raise SolverError(f"fixed-lag smoother failed at epoch {ep.index} (t={ep.t_s:.1f}): "
                              f"{one_line(exc)}") from None
        pose = est.atPose3(K.X(k))
        if not np.all(np.isfinite(pose.translation())):
            raise SolverError(f"fixed-lag smoother diverged at epoch {ep.index} (t={ep.t_s:.1f})")
        clocks = {s: est.atDouble(K.C(s, k)) for s in b.systems}
        drift = self.last.drift_s_s if self.last is not None else guess.drift_s_s
        if k > 0 and not jump and est.exists(K.C(b.systems[0], k - 1)):
            drift = (clocks[b.systems[0]] - est.atDouble(K.C(b.systems[0], k - 1))) / (ep.t_s - self._last_t)
        cov = None
        if self.covariance:
            try:
                c6 = self.smoother.marginalCovariance(K.X(k))  # tangent [rot, trans(body)]
                R = pose.rotation().matrix()
                J = R @ np.hstack([-_skew(b.lever), np.eye(3)])
                cov = J @ c6 @ J.T
            except RuntimeError:
                cov = None
        out = EpochEstimate(k, ep.t_s, pose, np.asarray(est.atPoint3(K.V(k))), clocks, float(drift),
                            time.perf_counter() - t0, cov)
        self._clock_chain = (self._clock_chain + [(k, ep.t_s, dict(clocks))])[-2:]
        # Keep the newest estimate of every state still in the window: when a state leaves
        # it, what remains is its fixed-lag smoothed estimate.
        self._window.append((k, ep.t_s))
        self.left = [self.smoothed[j] for j, _ in self._window if not est.exists(K.X(j)) and j in self.smoothed]
        self._window = [(j, t) for j, t in self._window if est.exists(K.X(j))]
        for j, t in self._window:
            self.smoothed[j] = EpochEstimate(j, t, est.atPose3(K.X(j)), np.asarray(est.atPoint3(K.V(j))),
                                             {s: est.atDouble(K.C(s, j)) for s in b.systems},
                                             0.0, float("nan"))
        self.last = out
        self._last_t = ep.t_s
        self.history.append(out)
        return out

    def _state_keys(self, k: int) -> list[int]:
        keys = [K.X(k), K.V(k), K.B(k)] + [K.C(s, k) for s in self.builder.systems]
        return keys

    def trajectory(self, frame: EnuFrame, lever_arm_m: np.ndarray, method: str = "fgo_fixed_lag",
                   smoothed: bool = True) -> Trajectory:
        """Estimates so far: fixed-lag smoothed (each state as it left the window, or the latest
        for those still in it) or, with ``smoothed=False``, each as output right after its epoch
        (zero delay). Latencies are the per-epoch processing times either way."""
        h = [self.smoothed.get(e.k, e) for e in self.history] if smoothed else self.history
        clocks = {s: np.array([e.clocks_s[s] for e in h]) for s in self.builder.systems}
        t = true_times(h, clocks, self.s)
        est = Trajectory.from_poses(t, [e.pose for e in h], np.array([e.vel_enu for e in h]), clocks, frame,
                                    lever_arm_m, latency=np.array([e.latency_s for e in self.history]),
                                    method=method)
        est.runtime_s = float(np.sum(est.latency_s))
        return est


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def run_fixed_lag(epochs: list[GnssEpoch], settings: GraphSettings, frame: EnuFrame,
                  lever_arm_m: np.ndarray, systems: list[str], method: str = "fgo_fixed_lag",
                  extra=None, progress=None) -> Trajectory:
    """Replay epochs through a :class:`FixedLagEstimator` (``extra(k)``: more factors for epoch k)."""
    if not epochs:
        raise SolverError("no GNSS epochs to solve")
    est = FixedLagEstimator(settings, frame, lever_arm_m, systems)
    for k, ep in enumerate(epochs):
        est.process(ep, extra(k) if extra is not None else None)
        if progress is not None:
            progress(k / len(epochs))
    out = est.trajectory(frame, lever_arm_m, method)
    out.info["filter"] = est.trajectory(frame, lever_arm_m, method + "_filter", smoothed=False)
    return out
