"""Offline full-batch solves on what a navigator's front end produced.

The batch is offline: it **looks ahead**. It takes the navigator's per-epoch records (GNSS
epochs, odometry, city-model matches, the LiDAR products) and solves the whole drive at once
(Levenberg-Marquardt, marginal covariances). Then, where configured, it re-decides with the
smoothed trajectory what the navigator could only decide at its predictions, and solves again:

- ``redecide``: the NLOS decisions (LiDAR wall map, city-model ray casting, with the C/N0
  envelope the navigator learnt over the whole drive) at the smoothed poses;
- ``rematch``: the scan-to-model matches from the smoothed poses.

``fgo_batch`` and ``fusion_batch`` are this on the ``fgo_fixed_lag`` and ``fusion_fixed_lag``
navigators' records; the run report says that they look ahead.
"""

from __future__ import annotations

import time

import gtsam
import numpy as np

from ..errors import SolverError
from ..estimators.batch import solve_batch
from ..factors import keys as K
from ..factors.lidar_odometry import lidar_odometry_factor
from ..factors.pose_prior import position_prior_factor
from ..factors.robust import robustify
from ..gnss.noise_scale import scaled_epoch
from ..trajectory import Trajectory
from .matching import CityModelMatcher, PriorMatch, freed_match
from .navigator import EpochRecord, Navigator, heading_stand_in
from .nlos import EpochDecisions, NlosDecider
from .settings import NavigatorSettings


def _pose(tr: Trajectory, k: int) -> gtsam.Pose3 | None:
    q = tr.quat_xyzw[k] if tr.quat_xyzw is not None else None
    if q is None or not (tr.available[k] and np.isfinite(q).all() and np.isfinite(tr.body_enu_m[k]).all()):
        return None
    return gtsam.Pose3(gtsam.Rot3.Quaternion(q[3], q[0], q[1], q[2]), gtsam.Point3(*tr.body_enu_m[k]))


class OfflineBatch:
    """Batch solves over a navigator's records (see the module docstring).

    Epochs before the navigator started (no snapshot fix yet) join with their uncorrected
    measurements; the batch interpolates their initial values, which only an offline solver can.
    """

    def __init__(self, nav: Navigator, name: str = "batch", settings: NavigatorSettings | None = None) -> None:
        self.nav = nav
        self.name = name
        self.records: list[EpochRecord] = nav.records
        self.settings = settings or nav.s  # e.g. other robust kernels on the same records
        self.platform = nav.platform
        self.decisions: list[EpochDecisions | None] = [r.decisions for r in self.records]
        self.priors: dict[int, PriorMatch] = {r.k: r.prior for r in self.records if r.prior is not None}
        r = self.settings.fusion.prior_robust
        self._prior_kernel = (r.kernel, r.k)

    def _epochs(self):
        return [r.used if r.used is not None else r.epoch for r in self.records]

    def _extra(self, use_priors: bool):
        recs = self.records

        def extra(k: int) -> gtsam.NonlinearFactorGraph:
            g = gtsam.NonlinearFactorGraph()
            r = recs[k]
            if r.odometry is not None and r.odometry.k_prev is not None:
                o = r.odometry
                g.add(lidar_odometry_factor(K.X(k - 1), K.X(k), o.T_prev_curr, o.covariance_6x6))
            pm = self.priors.get(k) if use_priors else None
            if pm is not None and pm.ok:
                noise = robustify(gtsam.noiseModel.Gaussian.Covariance(pm.cov_enu_m2), *self._prior_kernel)
                g.add(position_prior_factor(K.X(k), pm.p_body_enu_m, pm.cov_enu_m2).cloneWithNewNoiseModel(noise))
            return g
        return extra

    def redecide(self, est: Trajectory, footprints) -> list:
        """Epochs re-decided at the poses of ``est`` (a fresh wall map, the learnt envelope)."""
        nav = self.nav
        dec = NlosDecider(self.settings.nlos_settings(), self.platform.frame, self.platform.lever_arm_m,
                          self.platform.T_body_lidar if nav.lidar is not None else None, footprints,
                          envelope=nav.decider.envelope.frozen() if hasattr(nav.decider.envelope, "frozen")
                          else nav.decider.envelope, city=nav.decider.city)
        out = []
        for k, r in enumerate(self.records):
            pose = _pose(est, k)
            if pose is None:
                out.append(r.used if r.used is not None else r.epoch)
                continue
            R_att = pose.rotation().matrix()
            if self.settings.ahrs_attitude:
                vel = est.vel_enu_m_s[k] if est.vel_enu_m_s is not None else None
                ahrs = nav.imu.orientation_at(r.epoch.t_s, causal=False, yaw_from=heading_stand_in(R_att, vel))
                R_att = ahrs if ahrs is not None else R_att
            d = dec.decide(r.epoch, R_att, np.asarray(pose.translation()), r.lidar)
            self.decisions[k] = d
            out.append(d.apply(scaled_epoch(r.epoch, r.noise_scale)))
        return out

    def rematch(self, est: Trajectory, matcher: CityModelMatcher) -> None:
        self.priors = {}
        for k, r in enumerate(self.records):
            pose = _pose(est, k)
            if pose is None or r.lidar is None or r.d_ep_fr is None:
                continue
            pm = freed_match(matcher, k, self.nav.lidar, r.lidar, r.d_ep_fr, pose, self.platform.T_body_lidar,
                             self.settings.fusion.odometry)
            if pm is not None:
                self.priors[k] = pm

    def solve(self, footprints=None, passes: int = 1, redecide: bool = True, rematch: bool = False,
              initial: Trajectory | None = None, progress=None) -> Trajectory:
        """``passes`` rounds of (re-decide, re-match, solve), from ``initial`` (default: the
        navigator's smoothed trajectory) or, with ``passes`` 0, one solve on the records as they are."""
        if not self.records:
            raise SolverError("no GNSS epochs to solve")
        t0 = time.perf_counter()
        p = self.platform
        g = self.settings.graph
        quick = g.model_copy(update={"marginals": False})
        imu = self.nav.imu if self.settings.imu else None
        noise = self.settings.fusion.imu_noise if self.settings.imu else None
        matcher = self.nav.matcher
        est = initial if initial is not None else self.nav.trajectory(smoothed=True)
        quick = quick if g.marginals else g
        epochs = self._epochs()
        if passes == 0:
            est = solve_batch(epochs, g, p.frame, p.lever_arm_m, list(p.systems), self.name,
                              extra=self._extra(True), initial=est, imu=imu, imu_noise=noise)
        for i in range(passes):
            if redecide:
                epochs = self.redecide(est, footprints)
            if rematch and matcher is not None:
                self.rematch(est, matcher)
            est = solve_batch(epochs, g if i == passes - 1 else quick, p.frame, p.lever_arm_m, list(p.systems),
                              self.name, extra=self._extra(True), initial=est, imu=imu, imu_noise=noise)
            if progress is not None:
                progress((i + 1) / passes)
        est.runtime_s = time.perf_counter() - t0
        est.info["passes"] = passes
        est.info["n_priors"] = int(sum(pm.ok for pm in self.priors.values()))
        est.info["looks_ahead"] = True
        est.n_sat = np.array([e.n for e in epochs], int)
        # states the navigator predicted through an outage have no measurement: the batch
        # interpolates them between both ends of the gap
        est.status = np.where(est.n_sat > 0, "fix", "predicted").astype(object)
        return est


__all__ = ["OfflineBatch"]
