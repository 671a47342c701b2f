"""The causal streaming navigator: events in, an estimate out after every GNSS epoch.

    event ─┬─ IMU samples   -> the IMU stream (attitude for perception, preintegration)
           ├─ LiDAR frame   -> KISS-ICP odometry, the frame kept for the next epoch
           └─ GNSS epoch t  -> predict the pose at t (last estimate + odometry, IMU or motion model)
                            -> front end at the prediction: NLOS decisions (LiDAR walls, city
                               model, online C/N0 envelope), scan-to-model match
                            -> factors into the iSAM2 fixed-lag smoother
                            -> zero-delay estimate of t, and the lag-smoothed estimates of the
                               states that left the window

Everything the navigator uses at t comes from events stamped at or before t: there is no first
pass over the drive and no statistic fitted on the future (``tests/navigation`` cuts the inputs
at a time T and checks that the zero-delay outputs before T do not move). The GNSS-only
configuration is the same object without LiDAR, city model or IMU.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import gtsam
import numpy as np

from ..errors import PgnssError, SolverError
from ..estimators.fixed_lag import EpochEstimate, FixedLagEstimator
from ..estimators.gnss_graph import GnssGraphBuilder, initial_guesses
from ..estimators.settings import PseudorangeMode
from ..factors import keys as K
from ..factors.lidar_odometry import lidar_odometry_factor
from ..factors.pose_prior import position_prior_factor
from ..factors.robust import robustify
from ..gnss.consistency import residuals_at
from ..gnss.epochs import GnssEpoch
from ..gnss.noise_scale import NoiseScale
from ..lidar.odometry import RelativePose
from ..platform import Platform
from ..sensors.imu import ImuStream
from .events import Event, GnssEvent, ImuEvent, LidarEvent, OrderChecker
from .lidar import LidarEpoch
from .matching import CityModelMatcher, PriorMatch, freed_match, search_radius_m, search_vouched
from .nlos import EpochDecisions, NlosDecider
from .odometry_gate import OdometryGate, OdometryVerdict, gnss_fix
from .outages import OutageBridge
from .settings import NavigatorSettings


@dataclass
class NavEstimate:
    """The navigator's estimate of one epoch.

    Attributes
    ----------
    k : epoch number in the stream;  t_s : GPS time of the estimate (the epoch's nominal time,
        less the receiver clock where the pseudoranges are undifferenced)
    status : 'fix' (GNSS measurements used), 'predicted' (none: motion, odometry or IMU only)
        or 'unavailable' (not started yet: no snapshot fix so far)
    smoothed : False for the zero-delay output, True once the state left the window
    antenna_ecef_m : (3,);  pos_enu_m : (3,) body origin;  quat_xyzw : (4,) R_enu_body
    vel_enu_m_s : (3,);  cov_antenna_enu_m2 : (3, 3) or None;  clocks_s : receiver clocks
    decisions : the per-satellite NLOS decisions (None when not made)
    n_sat : satellites used;  latency_s : processing time of the epoch (front end included)
    """

    k: int
    t_s: float
    status: str
    smoothed: bool = False
    antenna_ecef_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    pos_enu_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    quat_xyzw: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    vel_enu_m_s: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    cov_antenna_enu_m2: np.ndarray | None = None
    clocks_s: dict[str, float] = field(default_factory=dict)
    decisions: EpochDecisions | None = None
    n_sat: int = 0
    latency_s: float = float("nan")
    sigma_h_pred_m: float = float("nan")


@dataclass
class EpochRecord:
    """What the front end produced for one epoch (for the offline batch and the reports)."""

    k: int
    state: int | None
    epoch: GnssEpoch
    used: GnssEpoch | None
    decisions: EpochDecisions | None
    odometry: RelativePose | None
    prior: PriorMatch | None
    lidar: LidarEpoch | None
    d_ep_fr: np.ndarray | None
    odometry_verdict: OdometryVerdict | None = None  # the gate's decision (``odometry``: None if rejected)
    noise_scale: float = 1.0  # the pseudorange sigmas' scale at this epoch (``gnss.noise_scale``)


class Navigator:
    """The fixed-lag factor-graph navigator (see the module docstring).

    Parameters
    ----------
    settings : what to use and how (:class:`NavigatorSettings`)
    platform : frame, lever arm, constellations, LiDAR and IMU extrinsics
    footprints : the city model in ENU (None or empty: none)
    lidar : a :class:`~pgnss_graph.navigation.lidar.LiveLidar` or ``RecordedLidar`` (None: no LiDAR)
    name : method name written into the trajectories
    """

    def __init__(self, settings: NavigatorSettings, platform: Platform, footprints=None, lidar=None,
                 name: str = "navigator") -> None:
        self.s = settings
        self.platform = platform
        self.name = name
        self.lidar = lidar
        fps = list(footprints or [])
        self.footprints = fps
        g = settings.graph
        self.imu = ImuStream.empty()
        use_imu = settings.imu
        self.estimator = FixedLagEstimator(g, platform.frame, platform.lever_arm_m, list(platform.systems),
                                           self.imu if use_imu else None,
                                           settings.fusion.imu_noise if use_imu else None,
                                           covariance=settings.covariance)
        self.builder = GnssGraphBuilder(g, platform.frame, platform.lever_arm_m, list(platform.systems))
        self.decider = NlosDecider(settings.nlos_settings(), platform.frame, platform.lever_arm_m,
                                   platform.T_body_lidar if lidar is not None else None, fps,
                                   envelope=settings.envelope())
        self.matcher = None
        if settings.city_model_priors and fps and lidar is not None:
            f = settings.fusion
            self.matcher = CityModelMatcher(fps, platform.T_body_lidar, f.matching, f.covariance, f.features,
                                            window_s=g.lag_s)
        r = settings.fusion.prior_robust
        self._prior_kernel = (r.kernel, r.k)
        self.odometry_gate = OdometryGate(settings.fusion.odometry_gate, settings.fusion.odometry.degenerate_below)
        self.undifferenced = g.pseudorange_mode == PseudorangeMode.UNDIFFERENCED
        self.noise_scale = NoiseScale(g.noise_scale, single_differences=not self.undifferenced)
        self.k = -1
        self._t_last: float | None = None
        self._state_k: dict[int, int] = {}     # state index -> epoch number
        self._epoch_state: dict[int, int] = {}  # epoch number -> state index
        self._k_last = -1                        # epoch number of the last state
        self._sigma_h: float | None = None       # horizontal sigma of the last estimate (effective)
        self._last_prior = -10**9
        self._last_search = -10**9
        self.history: list[NavEstimate] = []
        self.smoothed: dict[int, NavEstimate] = {}
        self.records: list[EpochRecord] = []
        self.keep_records = True
        self._order = OrderChecker()
        self.front_end_s: list[float] = []
        self.outages = OutageBridge(settings.bridge_gaps)

    # -- events ---------------------------------------------------------------------------------
    def push(self, ev: Event) -> list[NavEstimate]:
        """Consume one event; after a GNSS epoch, returns its zero-delay estimate followed by
        the lag-smoothed estimates of the states that left the window (else an empty list).
        Through a GNSS outage, any event also returns the predicted state it shows due
        (:meth:`bridge`)."""
        self._order(ev)
        if isinstance(ev, ImuEvent):
            self.imu.append(ev.samples)  # the motion up to a predicted state uses samples up to it only
            return self.bridge(ev.t_s)
        if isinstance(ev, LidarEvent):
            out = self.bridge(ev.t_s)  # before the frame: a predicted state never sees a later scan
            if self.lidar is not None:
                self.lidar.on_frame(ev)
            return out
        if isinstance(ev, GnssEvent):
            out = self.bridge(ev.t_s, gnss=True)
            return out + self._on_gnss(ev)
        raise PgnssError(f"unknown event {type(ev).__name__}")

    def bridge(self, t_s: float, gnss: bool = False) -> list[NavEstimate]:
        """Predicted states through a GNSS outage (:mod:`~pgnss_graph.navigation.outages`):
        at ``t_s`` when the data's clock shows a GNSS epoch missing (from the motion model and
        whatever else the navigator has up to then: LiDAR odometry, city-model matches, the
        IMU; status 'predicted', a covariance that grows); on the GNSS grid when the next GNSS
        epoch (``gnss``) is what shows the gap. A live system calls this on a timer when no
        other event comes."""
        out: list[NavEstimate] = []
        if self.estimator.last is None:
            return out
        in_outage = bool(self.history) and self.history[-1].status == "predicted"
        for t_p in self.outages.times(self._t_last, t_s, in_outage, gnss):
            out += self._on_gnss(GnssEvent(t_p, GnssEpoch.empty(t_p)), predicted=True)
        return out

    def run(self, events, progress=None, n_expected: int | None = None) -> "Navigator":
        """Push every event of an iterable (a replay); ``progress(fraction)`` per GNSS epoch."""
        n = 0
        for ev in events:
            self.push(ev)
            if progress is not None and isinstance(ev, GnssEvent) and n_expected:
                n += 1
                progress(min(n / n_expected, 1.0))
        self.finish()
        return self

    def finish(self) -> list[NavEstimate]:
        """End of the stream: the states still in the window get their final smoothed estimates."""
        out = []
        for j, e in sorted(self.estimator.smoothed.items()):
            k = self._state_k.get(j)
            if k is not None and k not in self.smoothed:
                out.append(self._estimate(k, e, smoothed=True))
        for ne in out:
            self.smoothed[ne.k] = ne
        return out

    # -- one GNSS epoch -------------------------------------------------------------------------
    def _on_gnss(self, ev: GnssEvent, predicted: bool = False) -> list[NavEstimate]:
        t_start = time.perf_counter()
        self.k += 1
        k = self.k
        ep = ev.epoch
        est = self.estimator
        started = est.last is not None
        if not predicted:
            self.outages.on_epoch(ep.t_s)
        if not started and not np.isfinite(ep.spp_ecef_m).all():
            out = NavEstimate(k, ep.t_s, "unavailable", latency_s=time.perf_counter() - t_start)
            self.history.append(out)
            self._record(EpochRecord(k, None, ep, None, None, None, None, None, None))
            return [out]
        j = est.k + 1  # the state this epoch becomes
        # until the first accepted match the window reaches back to the first state
        # (NavigatorOptions.hold_until_match_s); decided before this epoch's match, so that the
        # match's own update still reaches the held states before they leave
        window_s = None
        if self.matcher is not None and self._last_prior < 0 and self.s.hold_until_match_s > 0 and est.history:
            window_s = min(ep.t_s - est.history[0].t_s + 1.0, self.s.hold_until_match_s)
        # 1. prediction
        rel, odo_pose, P_pred = None, None, None
        if started:
            dt = ep.t_s - self._t_last
            if dt <= 0:
                raise SolverError(f"GNSS epochs must come in time order (t={ep.t_s} after {self._t_last})")
            if self.lidar is not None and self.s.odometry:
                rel = self.lidar.relative(self._k_last, self._t_last, k, ep.t_s)
            if rel is not None:
                odo_pose = est.last.pose.compose(rel.T_prev_curr)
                guess, P_pred = predict_with_odometry(est.last.pose, rel, est.predict_pose(dt),
                                                      self.s.graph.accel_psd_m2_s3 * dt ** 3 / 3.0)
            else:
                guess = est.predict_pose(dt)
        else:
            guess = initial_guesses([ep], self.builder)[0].pose
        sigma_h = self._predicted_sigma(rel, ep.t_s, P_pred)
        # 2. front end at the prediction
        R_att = guess.rotation().matrix()
        # an AHRS without heading lends its roll and pitch only: the yaw is the navigator's own
        ahrs = None
        if self.s.ahrs_attitude:
            ahrs = self.imu.orientation_at(ep.t_s, yaw_from=heading_stand_in(
                R_att, est.last.vel_enu if started else None))
        if ahrs is not None:
            R_att = ahrs
        le = self.lidar.at_epoch(ep.t_s) if self.lidar is not None else None
        dec = self.decider.decide(ep, R_att, np.asarray(guess.translation()), le, sigma_h)
        if dec.shadow is not None:
            # the shadow-matching fix is a better linearisation point than an uncertain prediction
            body = dec.shadow.antenna_enu_m - guess.rotation().matrix() @ np.asarray(self.platform.lever_arm_m, float)
            guess = gtsam.Pose3(guess.rotation(), gtsam.Point3(*body))
        # the residuals at the prediction tell the noise scale (gnss.noise_scale), before the epoch's factors
        ant_pred = np.asarray(self.builder.T.transformFrom(guess.transformFrom(self.builder.lever)))
        used, scale = self.noise_scale.decide(dec, ep, ant_pred)
        graph = gtsam.NonlinearFactorGraph()
        v_odo = None
        if rel is not None:
            # the odometry joins only if the epoch's GNSS does not side with the motion model against it
            cv = est.predict_pose(dt)
            v_odo = self._test_odometry(k, rel, used, odo_pose, cv, dt)
            if v_odo.accepted:
                graph.add(lidar_odometry_factor(K.X(est.last.k), K.X(j), rel.T_prev_curr, rel.covariance_6x6))
            else:
                rel, guess = None, cv  # bridged by the motion model; the batch does not see it either
        pm, d_ep_fr = None, None
        if self.matcher is not None and le is not None:
            d_ep_fr = self.lidar.epoch_to_frame(ep.t_s, le.t_ref_s)
            if d_ep_fr is not None:
                # lost: no accepted match for a while; a failed search waits as long again
                lost = k - self._last_prior > self.s.lost_after and k - self._last_search > self.s.lost_after
                sig = dec.shadow.sigma_h_m if dec.shadow is not None else sigma_h
                search = search_radius_m(lost, sigma_h, sig, self.s.search_m, self.s.max_search_m)
                if search and not search_vouched(used, self.s.search_min_redundancy,
                                                 self.s.search_consistency_probability):
                    search = None  # the prediction's sigma is unchecked here (NavigatorOptions)
                if search is not None:
                    pm = freed_match(self.matcher, k, self.lidar, le, d_ep_fr, guess, self.platform.T_body_lidar,
                                     self.s.fusion.odometry, search)
                if lost and pm is not None:
                    self._last_search = k
                if pm is not None and pm.ok:
                    graph.add(self._prior_factor(pm, j))
                    self._last_prior = k
        front_s = time.perf_counter() - t_start
        self.front_end_s.append(front_s)
        # 3. the smoother
        e = est.process(used, graph, pose_guess=guess if (started or dec.shadow is not None) else None,
                        window_s=window_s)
        e = dataclasses.replace(e, latency_s=e.latency_s + front_s)
        est.history[-1] = e
        self._state_k[j] = k
        self._epoch_state[k] = j
        self._k_last = k
        self._t_last = ep.t_s
        out = self._estimate(k, e, smoothed=False, decisions=dec, n_sat=used.n)
        out.sigma_h_pred_m = sigma_h
        self._sigma_h = self._effective_sigma(e, used, out.antenna_ecef_m)
        if pm is not None and pm.ok:
            self._sigma_h = min(self._sigma_h, float(np.sqrt(0.5 * np.trace(pm.cov_enu_m2[:2, :2]))) + 0.5)
        self.history.append(out)
        self._record(EpochRecord(k, j, ep, used, dec, rel, pm, le, d_ep_fr, v_odo, scale))
        res = [out]
        for left in est.left:
            kk = self._state_k.get(left.k)
            if kk is not None and kk not in self.smoothed:
                ne = self._estimate(kk, left, smoothed=True)
                self.smoothed[kk] = ne
                res.append(ne)
        return res

    def _test_odometry(self, k: int, rel: RelativePose, used: GnssEpoch, odo_pose: gtsam.Pose3,
                       cv_pose: gtsam.Pose3, dt: float) -> OdometryVerdict:
        """The gate's verdict on ``rel``: the epoch's GNSS fix against the odometry's prediction
        ``odo_pose`` and the motion model's ``cv_pose`` (each with its covariance, ENU)."""
        gate = self.odometry_gate
        n_meas = int(used.n)
        if not gate.s.enabled or n_meas < gate.s.min_measurements:
            return gate.test(k, rel.degeneracy, n_meas, free_frames=rel.free_frames)
        fix = gnss_fix(self.builder, used, odo_pose, self.estimator.last.clocks_s)
        P = np.eye(3) * (self._sigma_h if self._sigma_h is not None else self.s.init_sigma_h_m) ** 2
        R = self.estimator.last.pose.rotation().matrix()
        odo = (np.asarray(odo_pose.translation()), P + R @ rel.covariance_6x6[3:, 3:] @ R.T)
        q = self.s.graph.accel_psd_m2_s3 * dt ** 3 / 3.0
        motion = (np.asarray(cv_pose.translation()), P + q * np.eye(3))
        relative = R @ rel.covariance_6x6[3:, 3:] @ R.T + q * np.eye(3)
        return gate.test(k, rel.degeneracy, n_meas, fix, odo, motion, relative, rel.free_frames)

    def _predicted_sigma(self, rel, t_s: float, P_pred: np.ndarray | None = None) -> float:
        """Horizontal standard deviation (m) of the predicted antenna: the last estimate's,
        grown over the interval (by the odometry's and the motion model's combined uncertainty
        ``P_pred`` where there is odometry); the start-up value before the first."""
        if self._sigma_h is None:
            return self.s.init_sigma_h_m
        dt = t_s - self._t_last
        if rel is not None and P_pred is not None:
            return float(np.sqrt(self._sigma_h ** 2 + 0.5 * np.trace(P_pred[:2, :2])))
        q = 0.01 if rel is not None else self.s.graph.accel_psd_m2_s3 * dt * dt / 3.0
        return float(np.sqrt(self._sigma_h ** 2 + q * dt))

    def _effective_sigma(self, e: EpochEstimate, used: GnssEpoch, ant_ecef: np.ndarray) -> float:
        """The estimate's horizontal sigma: its marginal (or ``init_sigma_h_m`` without one),
        scaled up by the epoch's residual scale where the pseudoranges misfit their model (NLOS
        the decisions missed): the graph's covariance knows only the modelled noise."""
        c = e.cov_antenna_enu_m2
        sig = float(np.sqrt(max(0.5 * (c[0, 0] + c[1, 1]), 0.0))) if c is not None and np.isfinite(c).all() else 2.0
        return sig * max(1.0, residual_scale(used, ant_ecef, not self.undifferenced))

    def _record(self, r: EpochRecord) -> None:
        if self.keep_records:
            self.records.append(r)

    def _prior_factor(self, pm: PriorMatch, state: int) -> gtsam.NonlinearFactor:
        noise = robustify(gtsam.noiseModel.Gaussian.Covariance(pm.cov_enu_m2), *self._prior_kernel)
        return position_prior_factor(K.X(state), pm.p_body_enu_m, pm.cov_enu_m2).cloneWithNewNoiseModel(noise)

    def _estimate(self, k: int, e: EpochEstimate, smoothed: bool, decisions=None,
                  n_sat: int | None = None) -> NavEstimate:
        p = self.platform
        pose = e.pose
        ant_enu = np.asarray(pose.transformFrom(np.asarray(p.lever_arm_m, float)))
        q = pose.rotation().toQuaternion()
        t = e.t_s
        if self.undifferenced and e.clocks_s:
            # the state's time is the receiver's: true time = nominal tag - receiver clock
            t = t - next(iter(e.clocks_s.values()))
        prev = self.history[k] if smoothed and k < len(self.history) else None
        if n_sat is None:
            n_sat = prev.n_sat if prev is not None else 0
        status = "fix" if n_sat > 0 else "predicted"
        return NavEstimate(k, float(t), status, smoothed, p.frame.to_ecef(ant_enu), np.asarray(pose.translation()),
                           np.array([q.x(), q.y(), q.z(), q.w()]), np.asarray(e.vel_enu, float),
                           e.cov_antenna_enu_m2 if not smoothed else None, dict(e.clocks_s),
                           decisions if decisions is not None else (prev.decisions if prev is not None else None),
                           int(n_sat),
                           e.latency_s if not smoothed else (prev.latency_s if prev is not None else np.nan))

    # -- results --------------------------------------------------------------------------------
    def trajectory(self, smoothed: bool = False, name: str | None = None):
        """The estimates so far as one :class:`~pgnss_graph.trajectory.Trajectory`: zero-delay,
        or with ``smoothed`` each state as it left the window (the latest for those still in it)."""
        from ..trajectory import Trajectory

        hist = [self.smoothed.get(h.k, h) if smoothed else h for h in self.history]
        if smoothed:
            # states still in the window: their newest estimate
            for j, e in self.estimator.smoothed.items():
                kk = self._state_k.get(j)
                if kk is not None and kk not in self.smoothed:
                    hist[kk] = self._estimate(kk, e, smoothed=True)
        name = name or (self.name if smoothed else self.name + "_filter")
        return Trajectory.from_estimates(hist, self.platform.frame, name)


#: below this horizontal speed (m/s) the estimated velocity's direction is no heading
HEADING_MIN_SPEED_M_S = 2.0


def heading_stand_in(R_pred: np.ndarray, vel_enu_m_s: np.ndarray | None) -> np.ndarray:
    """(3, 3) rotation ENU <- body whose yaw stands in for an AHRS that gives none.

    While driving (``vel_enu_m_s`` (3,) at least ``HEADING_MIN_SPEED_M_S`` horizontally) the
    heading of the estimated velocity: a GNSS-only graph does not observe its yaw (its rotation
    turns freely: on the short drive it ended up 110-180 deg off), its velocity does. Otherwise
    ``R_pred``, the prediction's own rotation. A vehicle reversing would be 180 deg off.
    """
    if vel_enu_m_s is None or not np.isfinite(vel_enu_m_s).all():
        return R_pred
    if float(np.hypot(vel_enu_m_s[0], vel_enu_m_s[1])) < HEADING_MIN_SPEED_M_S:
        return R_pred
    yaw = float(np.arctan2(vel_enu_m_s[1], vel_enu_m_s[0]))
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def predict_with_odometry(last: gtsam.Pose3, rel: RelativePose, motion: gtsam.Pose3,
                          motion_var_m2: float) -> tuple[gtsam.Pose3, np.ndarray]:
    """The pose at the epoch from the last estimate: the odometry's prediction where its
    registrations constrain the motion, the motion model's ``motion`` (its position variance
    ``motion_var_m2`` per axis over the interval) where they leave it free; and the (3, 3) ENU
    covariance of that position about the last estimate.

    Both predictions start from the same last estimate, so its uncertainty cancels: the two
    positions are weighted by their own covariances over the interval alone (the odometry's
    translation block rotated into ENU). The rotation is the odometry's. Along a free direction
    (``lidar.degeneracy``) the odometry's position is wherever KISS-ICP drifted to (a corridor:
    10 m behind after a second), and a prediction there would place the NLOS decisions and the
    scan-to-model match at the wrong point.
    """
    odo = last.compose(rel.T_prev_curr)
    R = last.rotation().matrix()
    P_o = R @ rel.covariance_6x6[3:, 3:] @ R.T
    P_m = motion_var_m2 * np.eye(3)
    p_o, p_m = np.asarray(odo.translation()), np.asarray(motion.translation())
    K = P_m @ np.linalg.inv(P_m + P_o)
    p = p_m + K @ (p_o - p_m)
    P = (np.eye(3) - K) @ P_m
    return gtsam.Pose3(odo.rotation(), gtsam.Point3(*p)), 0.5 * (P + P.T)


def residual_scale(ep: GnssEpoch, antenna_ecef_m: np.ndarray, single_differences: bool) -> float:
    """Robust scale (1.4826 median |z|) of the epoch's clock-free normalised residuals at the
    antenna (``gnss.consistency.residuals_at``: pseudoranges or single differences minus ranges,
    each constellation's median, its clock, removed, over their sigmas; a constellation's only
    signal counts as a zero). 1 when they fit their noise model; 1 with fewer than five
    measurements or without a finite antenna."""
    z = residuals_at(ep, antenna_ecef_m, single_differences, singletons=True)
    return float(1.4826 * np.median(np.abs(z))) if z.size >= 5 else 1.0


__all__ = ["Navigator", "NavEstimate", "EpochRecord", "predict_with_odometry", "residual_scale"]
