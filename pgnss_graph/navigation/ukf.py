"""The reference UKF of Shetty & Gao as a navigator: the same events, the same front end.

Per GNSS epoch t: predict with the IMU samples that arrived since the previous epoch (constant
velocity without IMU); LiDAR odometry against the cloned previous pose; the front end at the
predicted pose (NLOS decisions with the fusion's settings, scan-to-model match) exactly as the
graph navigator runs it; IMU orientation; GNSS double differences (or clock-eliminated
pseudorange differences without a base). The odometry is tested as the graph tests it
(``navigation.odometry_gate``): the epoch's GNSS fix against the odometry's prediction (the
cloned pose composed with the interval) and the IMU / motion-model prediction; a rejected
interval is undone and the epoch runs from the prediction; so is one the filter's own prediction
(IMU attitude, motion model) contradicts. Nothing looks ahead: the paper's static initialisation
averages ``static_init_s`` of GNSS fixes, each consistent with its own pseudoranges
(``gnss.consistency.snapshot_consistency``: a deep canyon's first fixes can be hundreds of metres off), and
those epochs are reported unavailable; a start while driving takes the first consistent fix and
the Doppler's velocity.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from ..errors import PgnssError
from ..estimators.ukf import Ukf, UkfSettings, earth_rate_enu
from ..estimators.ukf.filter import UpdateInfo, antenna_of, chunks, initial_filter, pose_of, receiver_clocks
from ..estimators.ukf.smoother import SmootherStep, rts_smooth
from ..factors.geometry import ecef_T_enu
from ..gnss.consistency import snapshot_consistency
from ..gnss.epochs import GnssEpoch
from ..gnss.noise_scale import NoiseScale
from ..platform import Platform
from ..sensors.imu import ImuStream
from .events import Event, GnssEvent, ImuEvent, LidarEvent, OrderChecker
from .matching import CityModelMatcher, freed_match, search_radius_m
from .navigator import EpochRecord, NavEstimate
from .nlos import NlosDecider
from .odometry_gate import OdometryGate, OdometryVerdict, gnss_fix
from .outages import OutageBridge
from .settings import NavigatorSettings


class UkfNavigator:
    """Push events; after each GNSS epoch the filter's estimate of it (``NavEstimate``).

    Parameters
    ----------
    settings : the UKF's own settings
    front : the front end's settings (NLOS decisions, matching): the fusion navigator's, so the
        graph and the filter are compared on identical inputs
    platform, footprints, lidar : as for :class:`~pgnss_graph.navigation.navigator.Navigator`
    matcher : the city-model matcher (default: one on ``footprints`` when the front end uses priors)
    """

    def __init__(self, settings: UkfSettings, front: NavigatorSettings, platform: Platform, footprints=None,
                 lidar=None, name: str = "ukf", matcher=None) -> None:
        self.s = settings
        self.front = front
        self.platform = platform
        self.name = name
        self.lidar = lidar
        fps = list(footprints or [])
        self.imu = ImuStream.empty()
        self.decider = NlosDecider(front.nlos_settings(), platform.frame, platform.lever_arm_m,
                                   platform.T_body_lidar if lidar is not None else None, fps,
                                   envelope=front.envelope())
        self.matcher = matcher
        if matcher is None and front.city_model_priors and fps and lidar is not None:
            f = front.fusion
            self.matcher = CityModelMatcher(fps, platform.T_body_lidar, f.matching, f.covariance, f.features,
                                            window_s=front.graph.lag_s)
        # the filter takes double differences wherever there is a base (``_gnss_update``)
        self.noise_scale = NoiseScale(front.graph.noise_scale, single_differences=True)
        self._scale = 1.0
        self.lever = np.asarray(platform.lever_arm_m, float)
        self.T_ecef_enu = ecef_T_enu(platform.frame)
        self.omega_ie = earth_rate_enu(platform.frame) if settings.earth_rate else np.zeros(3)
        self.rot_cov = np.diag(np.asarray(settings.orientation_sigma_rad, float) ** 2)
        self.ukf: Ukf | None = None
        self._buf: list[tuple[float, np.ndarray]] = []
        self.k = -1
        self._last_k = -1
        self._t_last: float | None = None
        self._last_prior = -10**9
        self._last_search = -10**9
        self.counts = {"odometry": 0, "city_model": 0, "imu_orientation": 0, "dd": 0, "pr_diff": 0,
                       "rejected": 0, "excluded": 0, "resets": 0, "odometry_rejected": 0}
        self.nis: dict[str, list[float]] = {"odometry": [], "city_model": [], "imu_orientation": [], "gnss": []}
        self.init_info: dict = {}
        self._odo_refused_run = 0  # odometry intervals in a row the filter's prediction refused
        self._inconsistent = 0  # start-up fixes refused (inconsistent with their own pseudoranges)
        self.odometry_gate = OdometryGate(front.fusion.odometry_gate, front.fusion.odometry.degenerate_below)
        from ..estimators.gnss_graph import GnssGraphBuilder

        # the factors the gate's GNSS fix is solved with (the graph navigator's own)
        self._builder = GnssGraphBuilder(front.graph, platform.frame, platform.lever_arm_m, list(platform.systems))
        self.history: list[NavEstimate] = []
        self.records: list[EpochRecord] = []
        #: keep what the offline passes need (epoch records, the smoother's steps); a long live
        #: stream that wants neither can turn it off (memory then stays flat)
        self.keep_records = True
        self._order = OrderChecker()
        self.outages = OutageBridge(front.bridge_gaps)
        #: per epoch with a filter, what the offline smoother needs (k, step); see :meth:`smoothed`
        self.smoother_steps: list[tuple[int, SmootherStep]] = []

    def push(self, ev: Event) -> list[NavEstimate]:
        """Consume one event: the graph navigator's contract (predicted states through outages)."""
        self._order(ev)
        if isinstance(ev, ImuEvent):
            self.imu.append(ev.samples)
            return self.bridge(ev.t_s)
        if isinstance(ev, LidarEvent):
            out = self.bridge(ev.t_s)
            if self.lidar is not None:
                self.lidar.on_frame(ev)
            return out
        if isinstance(ev, GnssEvent):
            out = self.bridge(ev.t_s, gnss=True)
            self.outages.on_epoch(ev.t_s)
            est = self._on_gnss(ev)
            self.history.append(est)
            return out + [est]
        raise PgnssError(f"unknown event {type(ev).__name__}")

    def bridge(self, t_s: float, gnss: bool = False) -> list[NavEstimate]:
        """Predicted epochs through a GNSS outage (as :meth:`Navigator.bridge`)."""
        out: list[NavEstimate] = []
        if self.ukf is None:
            return out
        in_outage = bool(self.history) and self.history[-1].status == "predicted"
        for t_p in self.outages.times(self._t_last, t_s, in_outage, gnss):
            est = self._on_gnss(GnssEvent(t_p, GnssEpoch.empty(t_p)))
            self.history.append(est)
            out.append(est)
        return out

    def run(self, events, progress=None, n_expected: int | None = None) -> "UkfNavigator":
        n = 0
        for ev in events:
            self.push(ev)
            if progress is not None and isinstance(ev, GnssEvent) and n_expected:
                n += 1
                progress(min(n / n_expected, 1.0))
        return self

    def finish(self) -> list[NavEstimate]:
        return []

    def _note(self, info: UpdateInfo | None, key: str) -> None:
        if info is None:
            return
        if info.accepted:
            self.counts[key] += 1
            self.nis["gnss" if key in ("dd", "pr_diff") else key].append(info.nis)
        else:
            self.counts["rejected"] += 1

    def _predict(self, t_a: float, t_b: float) -> None:
        ukf, s = self.ukf, self.s
        if len(self.imu) == 0:
            ukf.predict_constant_velocity(t_b - t_a)
            return
        dts, gyro, acc, stale = self.imu.segments(t_a, t_b)
        i = 0
        while i < len(dts):  # runs of fresh IMU samples, and gaps bridged without it
            j = i
            while j < len(dts) and stale[j] == stale[i]:
                j += 1
            if stale[i]:
                ukf.predict_constant_velocity(float(dts[i:j].sum()))
            else:
                for sl in chunks(dts[i:j], s.predict_interval_s):
                    ukf.predict(dts[i:j][sl], gyro[i:j][sl], acc[i:j][sl])
            i = j

    def _on_gnss(self, ev: GnssEvent) -> NavEstimate:
        t_start = time.perf_counter()
        self.k += 1
        k = self.k
        ep0 = ev.epoch
        s = self.s
        frame = self.platform.frame
        lever = self.lever
        just_started = False
        rel = None
        prior = (None, None, None)  # this epoch's prediction, for the smoother (None: a start)
        if self.ukf is None:
            if np.isfinite(ep0.spp_ecef_m).all() and self._start_fix_ok(ep0):
                self._buf.append((ep0.t_s, frame.to_enu(ep0.spp_ecef_m)))
            else:
                self._buf = []  # the start averages consecutive consistent fixes only
            if self.lidar is not None and self._t_last is not None:
                rel = self.lidar.relative(k - 1, self._t_last, k, ep0.t_s)
            self._t_last = ep0.t_s
            if self._buf and (ep0.t_s - self._buf[0][0] >= s.static_init_s - 1e-9 or self._driving(ep0)):
                out = initial_filter(s, self._buf, ep0, k, self.imu if len(self.imu) else None, rel, frame,
                                     lever, self.omega_ie)
                if out is not None:
                    self.ukf, self.init_info = out
                    self.init_info["inconsistent_fixes"] = self._inconsistent
                    just_started = True
            if self.ukf is None:
                self._record(EpochRecord(k, None, ep0, None, None, rel, None, None, None))
                return NavEstimate(k, ep0.t_s, "unavailable", latency_s=time.perf_counter() - t_start)
        else:
            self._predict(self._t_last, ep0.t_s)
            prior = (self.ukf.x.copy(), self.ukf.P.copy(), self.ukf.transition)
            self.ukf.transition = None
            if s.use_odometry and self.lidar is not None and self.ukf.has_clone:
                rel = self.lidar.relative(self._last_k, self._t_last, k, ep0.t_s)
            self._t_last = ep0.t_s
        odo = rel if not just_started else None  # a start-up interval went into the initial state
        before = copy.deepcopy(self.ukf) if odo is not None else None
        odo_info = None
        if odo is not None:
            locked_out = s.odometry_lockout_after is not None and self._odo_refused_run >= s.odometry_lockout_after
            odo_info = self.ukf.update_odometry(odo.T_prev_curr, odo.covariance_6x6,
                                                gate_probability=None if locked_out else s.gate_probability)
            self._note(odo_info, "odometry")
        dec, ep, pm, le, d_ep_fr, lost = self._front_end(ep0, k)
        verdict = None
        if before is not None and odo_info is not None and not odo_info.accepted:
            # the prediction (IMU attitude, motion model) itself contradicts the interval
            from scipy.stats import chi2

            thr = float(chi2.ppf(s.gate_probability, 6)) if s.gate_probability is not None else float("inf")
            verdict = self.odometry_gate.reject(
                k, odo.degeneracy, odo_info.nis, thr, f"inconsistent with the filter's prediction: NIS "
                f"{odo_info.nis:.1f} > {thr:.1f} (6 dof)", odo.free_frames)
            self.counts["odometry_rejected"] += 1
            self._odo_refused_run += 1
            rel = None
        elif before is not None:
            self._odo_refused_run = 0
            verdict = self._test_odometry(k, before, ep, odo)
            if not verdict.accepted:
                # bridged by the IMU / motion model: the epoch again from the prediction, with
                # the front end's decisions and match as they were made
                self.ukf = before
                if odo_info is not None and odo_info.accepted:
                    self.counts["odometry"] -= 1
                    self.nis["odometry"].pop()
                self.counts["odometry_rejected"] += 1
                rel = None
        self._updates(ep, k, pm, lost, just_started)
        ukf = self.ukf
        self._record(EpochRecord(k, k, ep0, ep, dec, rel, pm, le, d_ep_fr, verdict, self._scale))
        if not (np.isfinite(ukf.P).all() and np.isfinite(ukf.x.vec).all()):
            self.counts["resets"] += 1  # diverged: start again from the next epochs' GNSS
            self.ukf, self._buf, self._last_k = None, [], -1
            return NavEstimate(k, ep0.t_s, "unavailable", decisions=dec, latency_s=time.perf_counter() - t_start)
        ant_enu, ant_cov = ukf.antenna_enu(lever)
        pose = ukf.pose
        q = pose.rotation().toQuaternion()
        clocks = receiver_clocks(ep, frame.to_ecef(ant_enu), list(self.platform.systems))
        t = ep0.t_s
        if ep.sd_m is None and clocks and np.isfinite(next(iter(clocks.values()))):
            t = t - next(iter(clocks.values()))  # true time = nominal tag - receiver clock
        if self.keep_records:
            self.smoother_steps.append((k, SmootherStep(*prior, ukf.x.copy(), ukf.P.copy())))
            ukf.mark()  # the map from this posterior to the next prediction (the smoother's)
        ukf.clone_pose()
        self._last_k = k
        return NavEstimate(k, float(t), "fix" if ep.n else "predicted", False, frame.to_ecef(ant_enu),
                           np.asarray(pose.translation()), np.array([q.x(), q.y(), q.z(), q.w()]), ukf.v,
                           ant_cov, clocks, dec, int(ep.n), time.perf_counter() - t_start)

    def _driving(self, ep: GnssEpoch) -> bool:
        """The epoch's Doppler says the vehicle drives: a start needs no static window to average
        (a consistent fix is where the filter starts)."""
        if not (self._buf and self._buf[-1][0] == ep.t_s):
            return False
        from ..gnss.velocity import doppler_velocity

        v_ecef, _, _ = doppler_velocity(ep, ep.spp_ecef_m)
        if not np.isfinite(v_ecef).all():
            return False
        v = self.platform.frame.R_enu_ecef @ v_ecef
        return bool(self.s.heading_min_speed_m_s <= np.hypot(v[0], v[1]) < 100.0)

    def _start_fix_ok(self, ep: GnssEpoch) -> bool:
        """A snapshot fix the filter may start from (``UkfSettings.init_consistency_probability``)."""
        p = self.s.init_consistency_probability
        if p is None:
            return True
        ok, q, dof = snapshot_consistency(ep, p, self.s.init_min_redundancy)
        self._inconsistent += int(not ok)
        return ok

    def _front_end(self, ep0, k: int):
        """The city-model match and the NLOS decisions at the filter's current pose (predicted,
        then moved by the odometry: all of time t)."""
        s, ukf = self.s, self.ukf
        le = self.lidar.at_epoch(ep0.t_s) if self.lidar is not None else None
        pm, d_ep_fr, lost = None, None, False
        if s.use_city_model and self.matcher is not None and le is not None:
            d_ep_fr = self.lidar.epoch_to_frame(ep0.t_s, le.t_ref_s)
            if d_ep_fr is not None:
                lost = (k - self._last_prior > self.front.lost_after
                        and k - self._last_search > self.front.lost_after)
                Pp = ukf.block_cov("p")
                sig = float(np.sqrt(max(0.5 * (Pp[0, 0] + Pp[1, 1]), 0.0)))
                search = search_radius_m(lost, sig, sig, self.front.search_m, self.front.max_search_m)
                if search is not None:
                    pm = freed_match(self.matcher, k, self.lidar, le, d_ep_fr, ukf.pose, self.platform.T_body_lidar,
                                     self.front.fusion.odometry, search)
                if lost and pm is not None:
                    self._last_search = k
        pose = ukf.pose
        R_att = pose.rotation().matrix()
        if self.front.ahrs_attitude:
            ahrs = self.imu.orientation_at(ep0.t_s, yaw_from=R_att)  # no AHRS heading: the filter's
            R_att = ahrs if ahrs is not None else R_att
        Pp = ukf.block_cov("p")
        sigma_h = float(np.sqrt(max(0.5 * (Pp[0, 0] + Pp[1, 1]), 0.0)))
        dec = self.decider.decide(ep0, R_att, np.asarray(pose.translation()), le, sigma_h)
        ant_pred = np.asarray(self.T_ecef_enu.transformFrom(pose.transformFrom(self.lever)))
        used, self._scale = self.noise_scale.decide(dec, ep0, ant_pred)
        return dec, used, pm, le, d_ep_fr, lost

    def _gnss_update(self, ukf: Ukf, ep):
        use_sd = ep.sd_m is not None and int(np.isfinite(ep.sd_m).sum()) >= 2
        systems = list(self.platform.systems)
        info = (ukf.update_double_differences(ep, self.T_ecef_enu, self.lever, systems) if use_sd
                else ukf.update_pseudoranges(ep, self.T_ecef_enu, self.lever, systems))
        return info, ("dd" if use_sd else "pr_diff")

    def _orientation_cov(self, t_s: float) -> np.ndarray:
        """(3, 3) noise of an AHRS orientation update: the settings' floor, or what the message
        states for itself where that is larger (an AHRS knows its own error better than a
        setting; read from the data as it arrives, so causal)."""
        stated = self.imu.stated_sigma_rad(t_s)
        floor = np.asarray(self.s.orientation_sigma_rad, float)
        if stated is None:
            return self.rot_cov
        return np.diag(np.fmax(floor, np.nan_to_num(stated, nan=0.0)) ** 2)

    def _updates(self, ep, k: int, pm, lost: bool, just_started: bool) -> None:
        """City-model prior, IMU orientation and GNSS updates of the epoch."""
        s, ukf = self.s, self.ukf
        if pm is not None and pm.ok:
            info = ukf.update_position_prior(pm.p_body_enu_m, pm.cov_enu_m2,
                                             gate_probability=None if lost else s.gate_probability)
            self._note(info, "city_model")
            if info.accepted:
                self._last_prior = k
        if s.use_imu_orientation and not just_started:
            got = self.imu.orientation_sample(ep.t_s)
            rot_cov = self._orientation_cov(ep.t_s)
            if got is not None and got[1]:
                self._note(ukf.update_orientation(got[0], rot_cov, s.gate_probability), "imu_orientation")
            elif got is not None:  # an AHRS without heading measures roll and pitch only
                self._note(ukf.update_tilt(got[0], rot_cov[:2, :2], s.gate_probability), "imu_orientation")
        if s.use_gnss:
            info, key = self._gnss_update(ukf, ep)
            if info is not None:
                self.counts["excluded"] += info.n_excluded
            self._note(info, key)

    def _test_odometry(self, k: int, before: Ukf, ep, rel) -> OdometryVerdict:
        """The gate's verdict on ``rel``, as the graph navigator's: the epoch's GNSS fix against
        the odometry's prediction (the cloned previous pose composed with ``rel``) and the
        motion model's (the IMU / constant-velocity prediction ``before`` the odometry)."""
        gate = self.odometry_gate
        n_meas = int(ep.n)
        if not gate.s.enabled or n_meas < gate.s.min_measurements or not self.s.use_gnss:
            return gate.test(k, rel.degeneracy, n_meas, free_frames=rel.free_frames)
        from ..estimators.ukf.filter import clone_pose_of

        prev = clone_pose_of(before.x)
        odo_pose = prev.compose(rel.T_prev_curr)
        clocks = receiver_clocks(ep, self.platform.frame.to_ecef(np.asarray(odo_pose.transformFrom(self.lever))),
                                 list(self.platform.systems))
        fix = gnss_fix(self._builder, ep, odo_pose, {s: (c if np.isfinite(c) else 0.0) for s, c in clocks.items()})
        R = prev.rotation().matrix()
        P_prev = before.block_cov("clone_p")
        odo = (np.asarray(odo_pose.translation()), P_prev + R @ rel.covariance_6x6[3:, 3:] @ R.T)
        motion = (np.asarray(before.pose.translation()), before.block_cov("p"))
        # predicted position less the cloned one: the motion model's own uncertainty over the interval
        Ppc = before.block_cov("p", "clone_p")
        relative = (before.block_cov("p") + P_prev - Ppc - Ppc.T) + R @ rel.covariance_6x6[3:, 3:] @ R.T
        return gate.test(k, rel.degeneracy, n_meas, fix, odo, motion, relative, rel.free_frames)

    def _record(self, r: EpochRecord) -> None:
        if self.keep_records:
            self.records.append(r)

    def smoothed(self) -> list[NavEstimate]:
        """The history smoothed offline (unscented RTS over the whole pass,
        :mod:`~pgnss_graph.estimators.ukf.smoother`): each epoch with a filter state gets its
        smoothed pose, velocity and antenna covariance; the others are as the filter gave them.
        Not causal: an epoch's estimate uses every later one."""
        import dataclasses

        if not self.keep_records and self.history:
            raise PgnssError("the UKF kept no smoother steps (keep_records is off): nothing to smooth")
        ks = [k for k, _ in self.smoother_steps]
        states = dict(zip(ks, rts_smooth([st for _, st in self.smoother_steps])))
        frame = self.platform.frame
        out = []
        for est in self.history:
            got = states.get(est.k)
            if got is None or est.status == "unavailable":
                out.append(est)
                continue
            x, P = got
            ant_enu, ant_cov = antenna_of(x, P, self.lever)
            pose = pose_of(x)
            q = pose.rotation().toQuaternion()
            out.append(dataclasses.replace(est, smoothed=True, antenna_ecef_m=frame.to_ecef(ant_enu),
                                           pos_enu_m=np.asarray(pose.translation()),
                                           quat_xyzw=np.array([q.x(), q.y(), q.z(), q.w()]),
                                           vel_enu_m_s=x["v"].copy(), cov_antenna_enu_m2=ant_cov))
        return out

    def trajectory(self, name: str | None = None, smoothed: bool = False):
        """The filter's trajectory (zero-delay, causal), or with ``smoothed`` the offline
        unscented RTS smoothing of the same pass (:meth:`smoothed`; default name
        ``<name>_smoothed``)."""
        from ..trajectory import Trajectory

        if smoothed:
            tr = Trajectory.from_estimates(self.smoothed(), self.platform.frame, name or self.name + "_smoothed")
        else:
            tr = Trajectory.from_estimates(self.history, self.platform.frame, name or self.name)
        tr.info.update(self.counts)
        tr.info["n_priors"] = self.counts["city_model"]
        tr.info["nis"] = {key: np.array(v) for key, v in self.nis.items()}
        tr.info["init"] = self.init_info
        return tr


__all__ = ["UkfNavigator"]
