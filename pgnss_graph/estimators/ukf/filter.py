"""The navigation UKF of Shetty & Gao S(23)-(32): state, prediction, updates, initialisation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import gtsam
import numpy as np

from ...errors import SolverError
from ...factors.double_difference import dd_covariance, dd_error
from ...factors.geometry import ecef_T_enu, skew
from ...factors.lidar_odometry import between_error
from ...frames import EnuFrame, ecef_to_geodetic
from ...gnss.constants import C_M_S, OMEGA_E_GPS_RAD_S
from ...gnss.epochs import GnssEpoch
from ...gnss.geometry import geometric_range_m
from ...lidar.odometry import RelativePose
from ...sensors.imu import ImuStream, with_yaw_of
from ...sim.imu import GRAVITY_M_S2
from .settings import UkfSettings
from .sigma_points import Block, SigmaPointFilter, State, StateBatch, StateLayout, UpdateInfo, sym
from .so3 import rot_matrix, so3_exp, so3_log

GRAVITY_ENU_M_S2 = np.array([0.0, 0.0, -GRAVITY_M_S2])


NAV_BLOCKS = [Block("p", "vec"), Block("v", "vec"), Block("theta", "rot"), Block("b_w", "vec"),
              Block("b_a", "vec"), Block("theta_ig", "rot")]
CLONE_BLOCKS = [Block("clone_p", "vec"), Block("clone_theta", "rot")]


def pose_of(x: State) -> gtsam.Pose3:
    """T_enu_body of a state."""
    return gtsam.Pose3(gtsam.Rot3(x["theta"]), gtsam.Point3(*x["p"]))


def clone_pose_of(x: State) -> gtsam.Pose3:
    return gtsam.Pose3(gtsam.Rot3(x["clone_theta"]), gtsam.Point3(*x["clone_p"]))


@dataclass
class DifferencedModel:
    """Differenced GNSS measurements of one epoch as a UKF measurement.

    h : State -> (m,) predicted-minus-measured differences (dd_error per constellation, stacked)
    R : (m, m) block-diagonal dense covariance;  groups : (system, satellite indices into the
    epoch, reference position within the group) per constellation
    """

    h: Callable[[State], np.ndarray]
    R: np.ndarray
    groups: list[tuple[str, np.ndarray, int]]
    kind: str

    @property
    def dim(self) -> int:
        return int(self.R.shape[0])

    def row_satellites(self) -> list[tuple[int, int]]:
        """(group, epoch satellite index) of each row (the non-reference satellite)."""
        rows = []
        for g, (_, idx, ref) in enumerate(self.groups):
            rows += [(g, int(i)) for j, i in enumerate(idx) if j != ref]
        return rows


def differenced_model(epoch: GnssEpoch, T_ecef_enu: gtsam.Pose3, lever_arm_m: np.ndarray,
                      systems: Sequence[str] | None = None, use_sd: bool = True,
                      exclude: set[int] | frozenset[int] = frozenset()) -> DifferencedModel | None:
    """Build the DD (``use_sd``) or between-satellite pseudorange difference measurement.

    Per constellation in ``systems`` (all of the epoch's when None) with at least two usable
    satellites, the reference is the highest elevation one; satellites in ``exclude`` (epoch
    indices) are left out. Values are ``sd_m``/``sd_sigma_m`` (DD) or ``pr_m``/``pr_sigma_m``
    (clock eliminated by differencing). None when nothing is usable.
    """
    lever = np.asarray(lever_arm_m, float)
    vals = epoch.sd_m if use_sd else epoch.pr_m
    sig = epoch.sd_sigma_m if use_sd else epoch.pr_sigma_m
    if vals is None or sig is None or epoch.n == 0:
        return None
    ok = np.isfinite(vals) & np.isfinite(sig) & (sig > 0)
    if exclude:
        ok[list(exclude)] = False
    groups, covs = [], []
    sys_list = list(dict.fromkeys(str(s) for s in epoch.system)) if systems is None else list(systems)
    for s in sys_list:
        idx = np.nonzero(ok & (epoch.system == s))[0]
        if idx.size < 2:
            continue
        el = np.where(np.isfinite(epoch.el_rad[idx]), epoch.el_rad[idx], -np.inf)
        ref = int(np.argmax(el))
        groups.append((s, idx, ref))
        covs.append(dd_covariance(sig[idx] ** 2, np.zeros(idx.size), ref))
    if not groups:
        return None
    from scipy.linalg import block_diag

    R = block_diag(*covs)
    data = [(np.asarray(vals[idx], float), epoch.sat_pos_ecef_m[idx], epoch.sat_clk_s[idx], ref)
            for _, idx, ref in groups]

    def h(x: State) -> np.ndarray:
        pose = pose_of(x)
        return np.concatenate([dd_error(pose, v, sats, clk, lever, T_ecef_enu, ref)
                               for v, sats, clk, ref in data])

    return DifferencedModel(h, R, groups, "dd" if use_sd else "pr_diff")


class Ukf(SigmaPointFilter):
    """Error-state UKF of Shetty & Gao S(23)-(32) in the ENU frame (see the module docstring).

    Parameters
    ----------
    settings : :class:`UkfSettings`
    p_enu_m, v_enu_m_s : (3,) initial position and velocity
    R_enu_body : (3, 3) (or Rot3 / quaternion xyzw) initial attitude
    b_w, b_a : (3,) initial biases;  R_ig : (3, 3) initial IMU-orientation offset
    P0 : (18, 18) initial covariance (default: diagonal from the settings)
    omega_ie_enu : (3,) Earth rate in ENU (rad/s) removed from the gyro; None: zero
    """

    def __init__(self, settings: UkfSettings, p_enu_m: np.ndarray, v_enu_m_s: np.ndarray,
                 R_enu_body: np.ndarray | gtsam.Rot3, b_w: np.ndarray | None = None,
                 b_a: np.ndarray | None = None, R_ig: np.ndarray | None = None,
                 P0: np.ndarray | None = None, omega_ie_enu: np.ndarray | None = None) -> None:
        layout = StateLayout(NAV_BLOCKS)
        vec = np.concatenate([np.asarray(p_enu_m, float), np.asarray(v_enu_m_s, float),
                              np.zeros(3) if b_w is None else np.asarray(b_w, float),
                              np.zeros(3) if b_a is None else np.asarray(b_a, float)])
        rots = np.stack([rot_matrix(R_enu_body), np.eye(3) if R_ig is None else rot_matrix(R_ig)])
        s = settings
        if P0 is None:
            P0 = np.diag(np.concatenate([
                np.full(3, s.init_pos_sigma_m), np.full(3, s.init_vel_sigma_m_s),
                [s.init_roll_pitch_sigma_rad, s.init_roll_pitch_sigma_rad, s.init_yaw_sigma_rad],
                np.full(3, s.init_gyro_bias_sigma_rad_s), np.full(3, s.init_accel_bias_sigma_m_s2),
                [s.init_imu_offset_roll_pitch_sigma_rad, s.init_imu_offset_roll_pitch_sigma_rad,
                 s.init_imu_offset_yaw_sigma_rad]]) ** 2)
        super().__init__(layout, State(layout, vec, rots), P0, s.alpha, s.beta, s.kappa)
        self.settings = s
        self.omega_ie_enu = np.zeros(3) if omega_ie_enu is None else np.asarray(omega_ie_enu, float)

    # -- accessors ---------------------------------------------------------------------------
    @property
    def p(self) -> np.ndarray:
        return self.x["p"].copy()

    @property
    def v(self) -> np.ndarray:
        return self.x["v"].copy()

    @property
    def R(self) -> np.ndarray:
        return self.x["theta"].copy()

    @property
    def pose(self) -> gtsam.Pose3:
        return pose_of(self.x)

    @property
    def has_clone(self) -> bool:
        return "clone_p" in self.layout.tangent

    def block_cov(self, a: str, b: str | None = None) -> np.ndarray:
        """Covariance block between state blocks ``a`` and ``b`` (tangent coordinates)."""
        return self.P[self.layout.tangent[a], self.layout.tangent[b or a]].copy()

    def antenna_enu(self, lever_arm_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Antenna position (3,) ENU and its covariance (3, 3) (:func:`antenna_of`)."""
        return antenna_of(self.x, self.P, lever_arm_m)

    # -- prediction ---------------------------------------------------------------------------
    def process_noise(self, dt_s: float, imu: bool = True) -> np.ndarray:
        """(dim, dim) additive tangent noise over ``dt_s`` (white-noise acceleration couples p
        and v; random walks elsewhere; clones are static)."""
        s, t = self.settings, float(dt_s)
        Q = np.zeros((self.layout.dim, self.layout.dim))
        ix = self.layout.tangent
        qa = s.accel_noise_m_s2_sqrt_hz**2 if imu else s.cv_accel_psd_m2_s3
        qg = s.gyro_noise_rad_s_sqrt_hz**2 if imu else s.cv_rot_psd_rad2_s
        I3 = np.eye(3)
        Q[ix["p"], ix["p"]] = qa * t**3 / 3 * I3
        Q[ix["p"], ix["v"]] = Q[ix["v"], ix["p"]] = qa * t**2 / 2 * I3
        Q[ix["v"], ix["v"]] = qa * t * I3
        Q[ix["theta"], ix["theta"]] = qg * t * I3
        if imu:
            Q[ix["b_w"], ix["b_w"]] = s.gyro_bias_rw_rad_s2_sqrt_hz**2 * t * I3
            Q[ix["b_a"], ix["b_a"]] = s.accel_bias_rw_m_s3_sqrt_hz**2 * t * I3
            Q[ix["theta_ig"], ix["theta_ig"]] = s.imu_offset_rw_rad_sqrt_s**2 * t * I3
        return Q

    def _kinematics(self, dts: np.ndarray, gyro: np.ndarray, acc: np.ndarray) -> Callable[[StateBatch], StateBatch]:
        g = GRAVITY_ENU_M_S2
        w_ie = self.omega_ie_enu

        def f(X: StateBatch) -> StateBatch:
            Y = StateBatch(X.layout, X.vec.copy(), X.rots.copy())
            p, v, R = X["p"].copy(), X["v"].copy(), X["theta"].copy()
            bw, ba = X["b_w"], X["b_a"]
            for dt, w, a in zip(dts, gyro, acc):
                w_b = w[None, :] - bw - np.einsum("nji,j->ni", R, w_ie)
                a_enu = np.einsum("nij,nj->ni", R, a[None, :] - ba) + g
                p = p + v * dt + 0.5 * a_enu * dt * dt
                v = v + a_enu * dt
                R = R @ so3_exp(w_b * dt)
            Y.set("p", p)
            Y.set("v", v)
            Y.set("theta", R)
            return Y

        return f

    def predict(self, dt_s: float | np.ndarray, gyro: np.ndarray, acc: np.ndarray) -> None:  # type: ignore[override]
        """IMU-driven prediction S(24)-(25) over one or several samples.

        Parameters
        ----------
        dt_s : float or (m,) seconds each sample is held (zero-order hold)
        gyro : (3,) or (m, 3) angular rate, body frame, rad/s (bias and Earth rate included)
        acc : (3,) or (m, 3) specific force, body frame, m/s^2
        """
        dts = np.atleast_1d(np.asarray(dt_s, float))
        gyro = np.atleast_2d(np.asarray(gyro, float))
        acc = np.atleast_2d(np.asarray(acc, float))
        if not (len(dts) == len(gyro) == len(acc)):
            raise ValueError("dt_s, gyro and acc must have the same number of samples")
        if dts.sum() <= 0:
            return
        super().predict(self._kinematics(dts, gyro, acc), self.process_noise(float(dts.sum()), imu=True))

    def predict_constant_velocity(self, dt_s: float) -> None:
        """No-IMU prediction: p += v dt, attitude and biases held, with process noise."""
        if dt_s <= 0:
            return

        def f(X: StateBatch) -> StateBatch:
            Y = StateBatch(X.layout, X.vec.copy(), X.rots.copy())
            Y.set("p", X["p"] + X["v"] * dt_s)
            return Y

        super().predict(f, self.process_noise(dt_s, imu=False))

    # -- stochastic cloning -------------------------------------------------------------------
    def clone_pose(self) -> None:
        """Copy (p, theta) into the state with their full cross-covariance (replacing any clone)."""
        self.marginalize([b.name for b in CLONE_BLOCKS])
        ix = self.layout.tangent
        J = np.zeros((6, self.layout.dim))
        J[0:3, ix["p"]] = np.eye(3)
        J[3:6, ix["theta"]] = np.eye(3)
        self.augment(CLONE_BLOCKS, self.x["p"].copy(), self.x["theta"][None].copy(), J)

    def drop_clone(self) -> None:
        self.marginalize([b.name for b in CLONE_BLOCKS])

    # -- measurement updates -------------------------------------------------------------------
    def update_odometry(self, T_prev_curr: gtsam.Pose3, cov6: np.ndarray,
                        pose_prev: gtsam.Pose3 | None = None, gate_probability: float | None = None) -> UpdateInfo:
        """LiDAR odometry S(26)-(27): relative body pose from the previous epoch.

        Uses the cloned previous pose (:meth:`clone_pose`) unless ``pose_prev`` is given, in
        which case that pose is held fixed (the paper's literal form; over-confident).
        ``cov6`` is in the Pose3 tangent [rot (rad), trans (m)] of the previous body frame.
        ``gate_probability``: rejected (state unchanged) when the NIS against the prediction
        exceeds that chi-square quantile (6 dof): the IMU's attitude sees a registration that
        turned the wrong way (KISS-ICP on the 16-beam open area: 11-41 deg in 7 of 81 intervals,
        with a stated 1-2 deg), which no position test can while the translation is free.
        """
        T_meas = T_prev_curr
        if pose_prev is not None:
            def h(x: State) -> np.ndarray:
                return between_error(pose_prev, pose_of(x), T_meas)
        else:
            if not self.has_clone:
                raise SolverError("odometry update needs a cloned previous pose (call clone_pose)")

            def h(x: State) -> np.ndarray:
                return between_error(clone_pose_of(x), pose_of(x), T_meas)

        return self.update(h, np.zeros(6), np.asarray(cov6, float), gate_probability=gate_probability,
                           label="odometry")

    def update_position_prior(self, p_body_enu_m: np.ndarray, cov_enu_m2: np.ndarray,
                              gate_probability: float | None = None) -> UpdateInfo:
        """City-model matching S(28): body-origin position in ENU with its ENU covariance."""
        return self.update(lambda X: X["p"], np.asarray(p_body_enu_m, float), np.asarray(cov_enu_m2, float),
                           batch=True, gate_probability=gate_probability, label="city_model")

    def update_orientation(self, R_meas: np.ndarray | gtsam.Rot3, cov3: np.ndarray,
                           gate_probability: float | None = None) -> UpdateInfo:
        """IMU orientation S(30): measured R_w_body = R_ig R_enu_body; error
        Log(R_meas^T R_ig R) in the measurement's right tangent (body frame), ``cov3`` (3, 3)."""
        Rm = rot_matrix(R_meas)

        def h(X: StateBatch) -> np.ndarray:
            return so3_log(np.einsum("ji,njk,nkl->nil", Rm, X["theta_ig"], X["theta"]))

        return self.update(h, np.zeros(3), np.asarray(cov3, float), batch=True,
                           gate_probability=gate_probability, label="imu_orientation")

    def update_tilt(self, R_meas: np.ndarray | gtsam.Rot3, cov2: np.ndarray,
                    gate_probability: float | None = None) -> UpdateInfo:
        """Roll and pitch of an AHRS that gives no heading: the measured up direction in the body
        frame, (R_ig R)^T e_z against R_meas^T e_z, its x and y components (small tilts: -pitch,
        roll errors about body y and x). ``cov2`` (2, 2): variances about body x and y (roll,
        pitch), as the first block of :meth:`update_orientation`'s ``cov3``; the yaw of
        ``R_meas`` does not enter."""
        Rm = rot_matrix(R_meas)
        up_meas = Rm[2, :2]
        c = np.asarray(cov2, float)
        cov = np.array([[c[1, 1], -c[1, 0]], [-c[0, 1], c[0, 0]]])  # (x, y) of up = (-d_pitch, d_roll)

        def h(X: StateBatch) -> np.ndarray:
            M = np.einsum("nij,njk->nik", X["theta_ig"], X["theta"])
            return M[:, 2, :2] - up_meas

        return self.update(h, np.zeros(2), cov, batch=True, gate_probability=gate_probability,
                           label="imu_tilt")

    def _update_differenced(self, epoch: GnssEpoch, T_ecef_enu: gtsam.Pose3, lever_arm_m: np.ndarray,
                            systems: Sequence[str] | None, use_sd: bool) -> UpdateInfo | None:
        """Gated update with fault exclusion: while the NIS fails the gate, drop the satellite
        with the largest standardised innovation (at most ``max_exclusions``)."""
        s = self.settings
        excluded: set[int] = set()
        while True:
            model = differenced_model(epoch, T_ecef_enu, lever_arm_m, systems, use_sd, excluded)
            if model is None:
                return None
            info = self.update(model.h, np.zeros(model.dim), model.R, gate_probability=s.gate_probability,
                               label=model.kind)
            info.n_excluded = len(excluded)
            if info.accepted or len(excluded) >= s.max_exclusions:
                return info
            z = np.abs(info.innovation) / np.sqrt(np.diag(info.S))
            _, sat = model.row_satellites()[int(np.argmax(z))]
            excluded.add(sat)

    def update_double_differences(self, epoch: GnssEpoch, frame: EnuFrame | gtsam.Pose3,
                                  lever_arm_m: np.ndarray, systems: Sequence[str] | None = None
                                  ) -> UpdateInfo | None:
        """GNSS double differences S(31) with the dense covariance S(22) (see
        :func:`differenced_model`). The base station is already in ``epoch.sd_m`` (single
        differences against its corrections). None when fewer than two SDs per constellation."""
        T = frame if isinstance(frame, gtsam.Pose3) else ecef_T_enu(frame)
        return self._update_differenced(epoch, T, lever_arm_m, systems, use_sd=True)

    def update_pseudoranges(self, epoch: GnssEpoch, frame: EnuFrame | gtsam.Pose3,
                            lever_arm_m: np.ndarray, systems: Sequence[str] | None = None
                            ) -> UpdateInfo | None:
        """Undifferenced pseudoranges with the receiver clock eliminated by between-satellite
        differences per constellation (no clock states; see the module docstring)."""
        T = frame if isinstance(frame, gtsam.Pose3) else ecef_T_enu(frame)
        return self._update_differenced(epoch, T, lever_arm_m, systems, use_sd=False)


# ---------------------------------------------------------------------------------------------
# Initialisation
# ---------------------------------------------------------------------------------------------
def antenna_of(x: State, P: np.ndarray, lever_arm_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Antenna position (3,) ENU of a state and its covariance (3, 3): J P J^T with
    J = [I (p), -R [l]x (theta)] (right perturbation)."""
    lever = np.asarray(lever_arm_m, float)
    R = x["theta"]
    J = np.zeros((3, x.layout.dim))
    J[:, x.layout.tangent["p"]] = np.eye(3)
    J[:, x.layout.tangent["theta"]] = -R @ skew(lever)
    return x["p"] + R @ lever, sym(J @ P @ J.T)


def earth_rate_enu(frame: EnuFrame) -> np.ndarray:
    """(3,) Earth rotation rate in the ENU frame at the frame origin, rad/s."""
    lat, _, _ = ecef_to_geodetic(frame.origin_ecef_m)
    lat = float(lat)
    return OMEGA_E_GPS_RAD_S * np.array([0.0, np.cos(lat), np.sin(lat)])


def roll_pitch_from_gravity(f_body_m_s2: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) rad of a static body from its mean specific force (3,) (body z up: a level
    IMU reads +g on z). ZYX convention, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    f = np.asarray(f_body_m_s2, float)
    return float(np.arctan2(f[1], f[2])), float(np.arctan2(-f[0], np.hypot(f[1], f[2])))



def chunks(dts: np.ndarray, interval_s: float) -> list[slice]:
    """Consecutive segments grouped so that each group spans about ``interval_s``."""
    if interval_s <= 0:
        return [slice(i, i + 1) for i in range(len(dts))]
    out, start, acc = [], 0, 0.0
    for i, d in enumerate(dts):
        acc += d
        if acc >= interval_s - 1e-9:
            out.append(slice(start, i + 1))
            start, acc = i + 1, 0.0
    if start < len(dts):
        out.append(slice(start, len(dts)))
    return out


def receiver_clocks(ep: GnssEpoch, ant_ecef: np.ndarray, systems: Sequence[str]) -> dict[str, float]:
    """Receiver clock per constellation given the antenna (median pseudorange residual, s)."""
    out = {}
    for s in systems:
        m = (ep.system == s) & np.isfinite(ep.pr_m)
        if not m.any():
            out[s] = float("nan")
            continue
        rng, _ = geometric_range_m(ep.sat_pos_ecef_m[m], ant_ecef)
        out[s] = float(np.median(ep.pr_m[m] - rng + C_M_S * ep.sat_clk_s[m]) / C_M_S)
    return out


def initial_filter(settings: UkfSettings, buf: list[tuple[float, np.ndarray]], ep: GnssEpoch, k: int,
                   imu: ImuStream | None, rel: RelativePose | None, frame: EnuFrame, lever: np.ndarray,
                   omega_ie: np.ndarray) -> tuple[Ukf, dict] | None:
    """The paper's static initialisation: averaged GNSS position, gravity -> roll/pitch, mean gyro
    -> gyro bias (when static); yaw from the IMU orientation, else from the first motion
    (Doppler velocity, or the GNSS displacement) with the body-frame direction of motion from
    the odometry (default: forward). A start while moving (the Doppler says so, whatever the
    accelerometers) takes the Doppler's velocity and, with an IMU orientation, its roll and pitch
    too. An AHRS without heading (``ImuStream.yaw_known``) lends roll and pitch only: the yaw
    comes from the motion, as without an AHRS. None while no heading is available yet."""
    s = settings
    t0, t1 = buf[0][0], ep.t_s
    info: dict = {"epoch": k}
    roll = pitch = 0.0
    bw = np.zeros(3)
    rp_sigma = s.init_roll_pitch_sigma_rad
    static = True
    R_meas = None
    tilt = None  # an orientation whose roll and pitch (only) are the AHRS's
    if imu is not None and len(imu.t_s):
        m = (imu.t_s >= t0 - 1e-6) & (imu.t_s <= t1 + 1e-6)
        if m.sum() >= 2:
            f = imu.acc_m_s2[m].mean(axis=0)
            static = bool(np.std(np.linalg.norm(imu.acc_m_s2[m], axis=1)) < 0.3
                          and np.linalg.norm(imu.gyro_rad_s[m].mean(axis=0)) < 0.05)
            roll, pitch = roll_pitch_from_gravity(f)
            if not static:
                rp_sigma = 3 * rp_sigma  # accelerations bias the gravity direction
        if s.use_imu_orientation:
            got = imu.orientation_sample(t1)
            if got is not None:
                R_meas, tilt = (got[0], None) if got[1] else (None, got[0])
    else:
        rp_sigma = max(rp_sigma, 0.05)  # ground vehicle assumed near level
    pts = np.array([b[1] for b in buf])
    moved = float(np.linalg.norm(pts[-1, :2] - pts[0, :2])) if len(pts) > 1 else 0.0
    # heading
    yaw_sigma = s.init_yaw_sigma_rad
    v0 = np.zeros(3)
    vel = None
    if np.isfinite(ep.spp_ecef_m).all():
        from ...gnss.velocity import doppler_velocity

        v_ecef, _, _ = doppler_velocity(ep, ep.spp_ecef_m)
        if np.isfinite(v_ecef).all() and np.linalg.norm(v_ecef) < 100.0:
            vel = frame.R_enu_ecef @ v_ecef
    body_dir = 0.0
    if rel is not None and np.linalg.norm(rel.T_prev_curr.translation()[:2]) > 0.2:
        tb = rel.T_prev_curr.translation()
        body_dir = float(np.arctan2(tb[1], tb[0]))
    moving = vel is not None and float(np.hypot(vel[0], vel[1])) >= s.heading_min_speed_m_s
    if R_meas is not None:
        yaw = float(gtsam.Rot3(R_meas).yaw())
        info["heading"] = "imu_orientation"
        if moving:
            # a start while driving (the first consistent fixes can come late): accelerometers
            # cannot tell a steady speed from standing still, the Doppler can
            static, v0 = False, vel.copy()
        if not static:
            # gravity is no level reference under acceleration (1.6 m/s^2 tilts it by 9 deg, and
            # q_ig would take that for the AHRS's mounting): the AHRS attitude itself
            r_ypr = gtsam.Rot3(R_meas).ypr()
            pitch, roll = float(r_ypr[1]), float(r_ypr[2])
            rp_sigma = s.init_roll_pitch_sigma_rad
    elif vel is not None and np.hypot(vel[0], vel[1]) >= s.heading_min_speed_m_s:
        speed = float(np.hypot(vel[0], vel[1]))
        yaw = float(np.arctan2(vel[1], vel[0])) - body_dir
        yaw_sigma = float(np.clip(0.3 / speed, 0.03, 0.5))
        info["heading"] = "doppler"
        static, v0 = False, vel.copy()
        if tilt is not None:  # moving: the AHRS's tilt, not the accelerations' (as above)
            r_ypr = gtsam.Rot3(tilt).ypr()
            pitch, roll = float(r_ypr[1]), float(r_ypr[2])
            rp_sigma = s.init_roll_pitch_sigma_rad
    elif moved >= s.heading_init_distance_m:
        d = pts[-1] - pts[0]
        yaw = float(np.arctan2(d[1], d[0])) - body_dir
        yaw_sigma = float(np.clip(2.0 * s.init_pos_sigma_m / moved, 0.05, 0.6))
        info["heading"] = "gnss_displacement"
        static = False
        dt = t1 - buf[0][0]
        v0 = d / max(dt, 1e-3)
    else:
        return None
    R0 = gtsam.Rot3.Ypr(yaw, pitch, roll).matrix()
    if static and imu is not None and len(imu.t_s):
        m = (imu.t_s >= t0 - 1e-6) & (imu.t_s <= t1 + 1e-6)
        if m.sum() >= 2:
            bw = imu.gyro_rad_s[m].mean(axis=0) - R0.T @ omega_ie
    averaged = static and moved < s.heading_init_distance_m
    ant = pts.mean(axis=0) if averaged else pts[-1]
    p0 = ant - R0 @ lever
    if R_meas is None and tilt is not None:
        R_meas = with_yaw_of(tilt, R0)  # its tilt misalignment only: the AHRS has no yaw to offset
    R_ig = R_meas @ R0.T if R_meas is not None else np.eye(3)
    vel_sigma = s.init_vel_sigma_m_s if static else max(s.init_vel_sigma_m_s, 1.0)
    spread = np.std(pts, axis=0) if averaged and len(pts) > 1 else np.zeros(3)
    pos_sigma = np.maximum(s.init_pos_sigma_m, s.init_spread_factor * spread)
    info["init_pos_sigma_m"] = [round(float(x), 2) for x in pos_sigma]
    P0 = np.diag(np.concatenate([
        pos_sigma, np.full(3, vel_sigma), [rp_sigma, rp_sigma, yaw_sigma],
        np.full(3, s.init_gyro_bias_sigma_rad_s), np.full(3, s.init_accel_bias_sigma_m_s2),
        [s.init_imu_offset_roll_pitch_sigma_rad, s.init_imu_offset_roll_pitch_sigma_rad,
         s.init_imu_offset_yaw_sigma_rad]]) ** 2)
    info.update(static=static, roll=roll, pitch=pitch, yaw=yaw, n_averaged=len(pts))
    return Ukf(s, p0, v0 if not static else np.zeros(3), R0, bw, None, R_ig, P0, omega_ie), info
