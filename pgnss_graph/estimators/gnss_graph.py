"""The navigation graph of GNSS epochs: states, factors and initial values.

States per epoch k: X(k) Pose3 T_enu_body, V(k) body velocity in ENU, C(s, k) one receiver
clock per constellation (s); the clock drift is the clock difference between epochs (as GTSAM's
native Doppler factor models it). With a base station, K(s, k) free rover-minus-base clock
differences carry the single differences (exact double differences). Between consecutive epochs:
constant velocity with attitude random walk, an optional non-holonomic constraint, and the clock
drift random walk over three epochs (a clock jump, detected from the snapshot clocks, cuts the
clock chain and the Doppler factors across it). The batch and fixed-lag estimators share this
builder, so both solve the same problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from ..factors import keys as K
from ..factors.doppler import native_doppler_factor
from ..factors.double_difference import single_difference_factor
from ..factors.geometry import ecef_T_enu
from ..factors.motion import (clock_second_difference_factor, free_motion_factor, nonholonomic_factor,
                              zero_bias_prior)
from ..factors.pseudorange import pseudorange_factor
from ..factors.robust import robustify
from ..frames import EnuFrame
from ..gnss.constants import C_M_S
from ..gnss.epochs import GnssEpoch
from ..gnss.geometry import geometric_range_m
from ..gnss.velocity import doppler_velocity
from .settings import GraphSettings, PseudorangeMode


@dataclass
class StateGuess:
    """Initial (or predicted) state of one epoch."""

    pose: gtsam.Pose3
    vel_enu: np.ndarray
    clocks_s: dict[str, float]
    drift_s_s: float


class GnssGraphBuilder:
    """Turns GNSS epochs into factors and values (shared by batch and fixed-lag estimators).

    Every factor is native GTSAM (pseudorange and Doppler with lever arm, ``ImuFactor`` as a
    constant-velocity model, linear clock factors), except the optional non-holonomic
    constraint, a Python CustomFactor.
    """

    def __init__(self, settings: GraphSettings, frame: EnuFrame, lever_arm_m: np.ndarray,
                 systems: list[str], imu=None, imu_noise=None) -> None:
        self.s = settings
        # optional IMU (factors.imu.ImuStream): preintegrated between epochs it covers
        self.imu = imu
        self.imu_noise = imu_noise
        self._imu_params = None
        self._imu_bias_keys: set[int] = set()
        self.frame = frame
        self.T = ecef_T_enu(frame)
        self.lever = np.asarray(lever_arm_m, float)
        self.systems = list(systems)
        self.use_sd = settings.pseudorange_mode == PseudorangeMode.DOUBLE_DIFFERENCE
        pr = settings.pseudorange_robust
        dp = settings.doppler_robust
        self._pr_kernel = (pr.kernel, pr.k)
        self._dop_kernel = (dp.kernel, dp.k)

    def antenna_ecef(self, guess: StateGuess) -> np.ndarray:
        return self.T.transformFrom(guess.pose.transformFrom(self.lever))

    def measurement_factors(self, ep: GnssEpoch, k: int, guess: StateGuess,
                            prev: tuple[int, float] | None) -> gtsam.NonlinearFactorGraph:
        """Pseudorange (or single-difference) and Doppler factors of epoch ``ep`` on state ``k``.

        ``prev`` = (index, time) of the previous state; Doppler factors need it (the drift is the
        clock difference), so none are made for the first epoch or after a clock jump.
        """
        g = gtsam.NonlinearFactorGraph()
        ant = self.antenna_ecef(guess)
        for i in range(ep.n):
            s = str(ep.system[i])
            if s not in self.systems:
                continue
            if self.use_sd:
                if ep.sd_m is None or not np.isfinite(ep.sd_m[i]):
                    continue
                f = single_difference_factor(K.X(k), K.K(s, k), ep.sd_m[i], ep.sat_pos_ecef_m[i],
                                             ep.sat_clk_s[i], self.lever, self.T, ep.sd_sigma_m[i])
                g.add(f.cloneWithNewNoiseModel(robustify(f.noiseModel(), *self._pr_kernel)))
            else:
                noise = robustify(gtsam.noiseModel.Isotropic.Sigma(1, float(ep.pr_sigma_m[i])),
                                  *self._pr_kernel)
                g.add(pseudorange_factor(K.X(k), K.C(s, k), ep.pr_m[i], ep.sat_pos_ecef_m[i],
                                         ep.sat_clk_s[i], self.lever, self.T, noise))
            if self.s.use_doppler and prev is not None and np.isfinite(ep.rate_m_s[i]):
                noise = robustify(gtsam.noiseModel.Isotropic.Sigma(1, float(ep.rate_sigma_m_s[i])),
                                  *self._dop_kernel)
                g.add(native_doppler_factor(K.X(k), K.V(k), K.C(s, prev[0]), K.C(s, k), ep.rate_m_s[i],
                                            ep.wavelength_m[i], ep.sat_pos_ecef_m[i],
                                            ep.sat_vel_ecef_m_s[i], ep.sat_clk_drift_s_s[i], ant,
                                            self.lever, self.T, ep.t_s - prev[1], noise))
        return g

    def motion_factors(self, i: int, j: int, dt_s: float, t_i_s: float | None = None,
                       outage: bool = False) -> gtsam.NonlinearFactorGraph:
        """Motion between states i and j (bias key B(i)): the preintegrated IMU where the builder
        has an IMU covering [t_i, t_i + dt] (bias random walk from B(i-1) when that step had the
        IMU too, else a prior), otherwise constant velocity and attitude random walk (its B(i)
        pinned at zero: that factor has no sensor bias); ``outage``: state j has no GNSS
        measurement, and the constant-velocity model takes ``outage_accel_psd_m2_s3``."""
        s = self.s
        g = gtsam.NonlinearFactorGraph()
        if self.imu is not None and t_i_s is not None:
            from ..factors.imu import (ImuNoise, bias_between_factor, bias_prior_factor, imu_factor,
                                       imu_params, preintegrate)

            noise = self.imu_noise or ImuNoise()
            if self.imu.covers(t_i_s, t_i_s + dt_s, noise.max_gap_s):
                if self._imu_params is None:
                    self._imu_params = imu_params(noise)
                pim = preintegrate(self.imu, t_i_s, t_i_s + dt_s, self._imu_params)
                g.add(imu_factor(K.X(i), K.V(i), K.X(j), K.V(j), K.B(i), pim))
                if (i - 1) in self._imu_bias_keys:
                    g.add(bias_between_factor(K.B(i - 1), K.B(i), dt_s, noise))
                else:
                    g.add(bias_prior_factor(K.B(i), noise))
                self._imu_bias_keys.add(i)
                if s.nonholonomic_sigma_m_s is not None:
                    g.add(nonholonomic_factor(K.X(j), K.V(j), s.nonholonomic_sigma_m_s))
                return g
        g.add(free_motion_factor(K.X(i), K.V(i), K.X(j), K.V(j), K.B(i), dt_s,
                                 s.outage_accel_psd_m2_s3 if outage else s.accel_psd_m2_s3, s.rot_psd_rad2_s))
        g.add(zero_bias_prior(K.B(i)))
        if s.nonholonomic_sigma_m_s is not None:
            g.add(nonholonomic_factor(K.X(j), K.V(j), s.nonholonomic_sigma_m_s))
        return g

    def motion_values(self, i: int) -> gtsam.Values:
        v = gtsam.Values()
        v.insert(K.B(i), gtsam.imuBias.ConstantBias())
        return v

    def clock_factors(self, idx: tuple[int, int, int], t: tuple[float, float, float],
                      clocks: tuple[dict[str, float], dict[str, float], dict[str, float]]
                      ) -> gtsam.NonlinearFactorGraph:
        """Clock-drift random walk over three consecutive states (per constellation)."""
        s = self.s
        g = gtsam.NonlinearFactorGraph()
        for sy in self.systems:
            g.add(clock_second_difference_factor(
                K.C(sy, idx[0]), K.C(sy, idx[1]), K.C(sy, idx[2]), t[1] - t[0], t[2] - t[1],
                s.clock_bias_psd_s2_s, s.clock_drift_psd_s2_s3,
                (clocks[0][sy], clocks[1][sy], clocks[2][sy])))
        return g

    def clock_anchor_factors(self, k: int, guess: StateGuess, sigma_s: float = 1e-3) -> gtsam.NonlinearFactorGraph:
        """Weak priors on clocks that a new clock chain starts from (first epoch, after a jump)."""
        g = gtsam.NonlinearFactorGraph()
        for sy in self.systems:
            g.add(gtsam.PriorFactorDouble(K.C(sy, k), guess.clocks_s[sy],
                                          gtsam.noiseModel.Isotropic.Sigma(1, sigma_s)))
        return g

    def prior_factors(self, k: int, guess: StateGuess) -> gtsam.NonlinearFactorGraph:
        """Weak priors fixing the gauge at the first state."""
        g = self.clock_anchor_factors(k, guess)
        g.add(gtsam.PriorFactorPose3(K.X(k), guess.pose, gtsam.noiseModel.Diagonal.Sigmas(
            np.array([0.1, 0.1, np.pi, 30.0, 30.0, 30.0]))))
        g.add(gtsam.PriorFactorPoint3(K.V(k), gtsam.Point3(*guess.vel_enu),
                                      gtsam.noiseModel.Isotropic.Sigma(3, 10.0)))
        return g

    def weak_clock_priors(self, k: int, guess: StateGuess) -> gtsam.NonlinearFactorGraph:
        """Negligible priors on each clock, so that a constellation without measurements for a
        while leaves no indeterminate variable behind: 10 ms (3,000 km) when pseudoranges fix
        the clocks; 1 us when single differences do and the clocks only carry the drift for
        the Doppler factors (their absolute value is then arbitrary, and a prior that weak
        would leave the system numerically indeterminate)."""
        sigma_s = 1e-6 if self.use_sd else 1e-2
        g = gtsam.NonlinearFactorGraph()
        for sy in self.systems:
            g.add(gtsam.PriorFactorDouble(K.C(sy, k), guess.clocks_s[sy],
                                          gtsam.noiseModel.Isotropic.Sigma(1, sigma_s)))
        return g

    def values(self, k: int, guess: StateGuess) -> gtsam.Values:
        v = gtsam.Values()
        v.insert(K.X(k), guess.pose)
        v.insert(K.V(k), gtsam.Point3(*guess.vel_enu))
        for sy in self.systems:
            v.insert(K.C(sy, k), float(guess.clocks_s[sy]))
        return v

    def sd_clock_values(self, ep: GnssEpoch, k: int, guess: StateGuess) -> tuple[gtsam.Values, list[int]]:
        """Initial values of the free per-epoch clock differences used by ``ep``'s SD factors."""
        v = gtsam.Values()
        keys = []
        if not self.use_sd or ep.sd_m is None:
            return v, keys
        p_ecef = self.antenna_ecef(guess)
        for sy in self.systems:
            m = (ep.system == sy) & np.isfinite(ep.sd_m)
            if not np.any(m):
                continue
            rng, _ = geometric_range_m(ep.sat_pos_ecef_m[m], p_ecef)
            k_s = float(np.median(ep.sd_m[m] - rng + C_M_S * ep.sat_clk_s[m]) / C_M_S)
            v.insert(K.K(sy, k), k_s)
            keys.append(K.K(sy, k))
        return v, keys

    def predict(self, prev: StateGuess, dt_s: float) -> StateGuess:
        """Constant-velocity prediction of the next state."""
        p = prev.pose.translation() + prev.vel_enu * dt_s
        return StateGuess(gtsam.Pose3(prev.pose.rotation(), gtsam.Point3(*p)), prev.vel_enu.copy(),
                          {s: c + prev.drift_s_s * dt_s for s, c in prev.clocks_s.items()},
                          prev.drift_s_s)


def clock_jumps(epochs: list[GnssEpoch], systems: list[str], threshold_s: float) -> np.ndarray:
    """(n,) True at epochs whose snapshot clock jumped from the previous epoch (beyond drift)."""
    n = len(epochs)
    jump = np.zeros(n, bool)
    if n < 3:
        return jump
    ref = systems[0]
    c = np.array([e.spp_clock_s.get(ref, np.nan) for e in epochs])
    t = np.array([e.t_s for e in epochs])
    dc = np.diff(c) / np.maximum(np.diff(t), 1e-6)
    ok = np.isfinite(dc)
    if ok.sum() < 3:
        return jump
    drift = np.median(dc[ok])
    step = np.abs(np.diff(c) - drift * np.diff(t))
    jump[1:] = np.where(np.isfinite(step), step > threshold_s, False)
    return jump


def initial_guesses(epochs: list[GnssEpoch], builder: GnssGraphBuilder) -> list[StateGuess]:
    """States from the snapshot solutions (positions, clocks) and Doppler velocities, with gaps
    filled by interpolation in time and headings from the velocity."""
    frame, lever = builder.frame, builder.lever
    n = len(epochs)
    t = np.array([e.t_s for e in epochs])
    ant = np.array([frame.to_enu(e.spp_ecef_m) if np.isfinite(e.spp_ecef_m).all() else [np.nan] * 3
                    for e in epochs])
    vel = np.full((n, 3), np.nan)
    drift = np.full(n, np.nan)
    for i, e in enumerate(epochs):
        if np.isfinite(e.spp_ecef_m).all():
            v_ecef, d, _ = doppler_velocity(e, e.spp_ecef_m)
            if np.isfinite(v_ecef).all() and np.linalg.norm(v_ecef) < 100.0:
                vel[i] = frame.R_enu_ecef @ v_ecef
                drift[i] = d
    ant = _fill(t, ant)
    vel = _fill(t, np.where(np.isfinite(vel), vel, np.nan))
    if not np.isfinite(vel).all():
        vel = np.zeros((n, 3))
    drift = _fill(t, drift[:, None])[:, 0]
    if not np.isfinite(drift).all():
        drift = np.zeros(n)
    clocks = {}
    for sy in builder.systems:
        c = np.array([e.spp_clock_s.get(sy, np.nan) for e in epochs])
        if not np.isfinite(c).any():
            ref = np.array([next((v for v in e.spp_clock_s.values() if np.isfinite(v)), np.nan) for e in epochs])
            c = ref
        clocks[sy] = _fill(t, c[:, None])[:, 0]
        if not np.isfinite(clocks[sy]).all():
            clocks[sy] = np.zeros(n)
    out = []
    yaw = 0.0
    for i in range(n):
        if np.hypot(vel[i, 0], vel[i, 1]) > 1.0:
            yaw = float(np.arctan2(vel[i, 1], vel[i, 0]))
        rot = gtsam.Rot3.Yaw(yaw)
        body = ant[i] - rot.matrix() @ lever
        out.append(StateGuess(gtsam.Pose3(rot, gtsam.Point3(*body)), vel[i].copy(),
                              {sy: float(clocks[sy][i]) for sy in builder.systems}, float(drift[i])))
    return out


def _fill(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaN rows (columns independently); ends held."""
    x = np.array(x, float)
    for j in range(x.shape[1]):
        ok = np.isfinite(x[:, j])
        if ok.sum() == 0:
            continue
        x[:, j] = np.interp(t, t[ok], x[ok, j])
    return x
