"""GNSS signal simulation: what a receiver in the true world tracks, and with which errors.

Per epoch and satellite (plane-wave geometry from the antenna):

1. Line of sight: the antenna-to-satellite ray is cast against the true world (buildings, facade
   detail, furniture, parked cars) and the moving vehicles at that instant. Tree crowns do not
   block but attenuate (C/N0 - ``foliage_loss_db``).
2. Specular single-bounce reflections by the mirror-image method: for each wall (vertical
   rectangle) in range, with the antenna at perpendicular distance alpha in front of it and the
   satellite in front of it (s . n > 0), the image antenna A' = A - 2 alpha n, the reflection
   point P = A' + (alpha / s.n) s must lie inside the wall rectangle, and both legs (P -> sky
   and P -> A) must be free. The excess path is 2 alpha (s . n) = 2 alpha cos(el) cos(daz).
3. A blocked signal with a valid reflection is tracked as ``nlos_reflected`` (shortest valid
   excess, C/N0 minus a reflection loss). Without one, a configurable share of blocked signals
   still arrives as ``nlos_diffuse`` with a random delay no wall model explains; the rest are
   not tracked. LOS signals that also have a valid reflection get code multipath.
4. Errors: Klobuchar ionosphere scaled by a true-vs-broadcast factor, Saastamoinen troposphere
   scaled likewise, a signal-in-space range error per satellite (common to rover and base), the
   receiver clock (bias, drift, random walk), C/N0-dependent code noise, carrier phase with an
   integer ambiguity per tracking arc, Doppler from the range rate and clock drift.

The pseudorange model is exactly the one the solvers invert (``gnss.geometry`` range with the
Sagnac term, satellite clock minus the broadcast group delay), plus the simulated errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..citymodel.mesh import RayScene, Walls
from ..citymodel.reflection import shortest_free_reflection
from ..frames import EnuFrame, azimuth_elevation, ecef_to_geodetic
from ..gnss.atmosphere import klobuchar_delay_m, saastamoinen_delay_m
from ..gnss.constants import C_M_S, F_L1_HZ, FREQ_HZ
from ..gnss.ephemeris import group_delay_s, satellite_states
from ..gnss.geometry import geometric_range_m
from ..gnss.rinex.nav import NavData
from .scenario import ClockModel, Gnss
from .traffic import MovingVehicles, ray_box_hits

LOS, NLOS_REFLECTED, NLOS_DIFFUSE = "los", "nlos_reflected", "nlos_diffuse"
SIGNAL_OF_SYSTEM = {"G": ("C1C", "L1C", "D1C", "S1C"), "C": ("C2I", "L2I", "D2I", "S2I")}


@dataclass
class Environment:
    """What the signals meet (None members mean an open-sky receiver)."""

    frame: EnuFrame
    solid: RayScene | None
    foliage: RayScene | None
    walls: Walls | None
    vehicles: MovingVehicles | None


@dataclass
class ReceiverTruth:
    """A simulated receiver's tracked signals (long form, sorted by epoch) and truth.

    Attributes
    ----------
    tag_s : (n_epochs,) receiver time tags, seconds since the scenario start (receiver clock)
    t_true_s : (n_epochs,) true GPS time of each measurement, seconds since the scenario start
    clock_s : (n_epochs,) receiver clock offset at each epoch
    antenna_ecef_m : (n_epochs, 3) true antenna positions
    rec_epoch, rec_sat : (n,) record epoch index and satellite
    pr_m, phase_cyc, doppler_hz, cn0_dbhz : (n,) observables
    lli : (n,) loss-of-lock indicator (1 at the start of a tracking arc)
    state : (n,) 'los', 'nlos_reflected' or 'nlos_diffuse'
    excess_m : (n,) true excess path (NLOS delay; 0 for LOS)
    multipath_m : (n,) code multipath error on LOS signals
    """

    tag_s: np.ndarray
    t_true_s: np.ndarray
    clock_s: np.ndarray
    antenna_ecef_m: np.ndarray
    rec_epoch: np.ndarray
    rec_sat: np.ndarray
    pr_m: np.ndarray
    phase_cyc: np.ndarray
    doppler_hz: np.ndarray
    cn0_dbhz: np.ndarray
    lli: np.ndarray
    state: np.ndarray
    excess_m: np.ndarray
    multipath_m: np.ndarray


class SatelliteErrors:
    """Error processes shared by every receiver (functions of time and satellite)."""

    def __init__(self, sats: np.ndarray, cfg: Gnss, rng: np.random.Generator) -> None:
        n = sats.size
        self.index = {str(s): i for i, s in enumerate(sats)}
        s = cfg.sisre_sigma_m / np.sqrt(2.0)
        self.sis_bias = rng.normal(0.0, s, n)
        self.sis_amp = rng.normal(0.0, s, n)
        self.sis_period = rng.uniform(2000.0, 8000.0, n)
        self.sis_phase = rng.uniform(0.0, 2 * np.pi, n)
        self.iono_global = 1.0 + cfg.iono_scale_error_sigma * rng.standard_normal()
        self.iono_sat = 1.0 + 0.1 * rng.standard_normal(n)
        self.tropo_global = 1.0 + cfg.tropo_scale_error_sigma * rng.standard_normal()

    def sisre_m(self, sats: np.ndarray, t_s: float) -> np.ndarray:
        i = np.array([self.index[str(s)] for s in sats], dtype=int)
        return self.sis_bias[i] + self.sis_amp[i] * np.sin(2 * np.pi * t_s / self.sis_period[i]
                                                           + self.sis_phase[i])

    def iono_factor(self, sats: np.ndarray) -> np.ndarray:
        i = np.array([self.index[str(s)] for s in sats], dtype=int)
        return self.iono_global * self.iono_sat[i]


def clock_series(tags_s: np.ndarray, cfg: ClockModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Receiver clock offset (s) and drift (s/s) at the tags: bias + integrated random-walk drift."""
    dt = np.diff(tags_s, prepend=tags_s[0])
    drift = cfg.drift_s_s + np.cumsum(cfg.drift_random_walk_s_s_per_sqrt_s * np.sqrt(dt)
                                      * rng.standard_normal(tags_s.size))
    offset = cfg.bias_s + np.cumsum(drift * dt)
    return offset, drift


def _free(env: Environment, origins: np.ndarray, dirs: np.ndarray, t_far: np.ndarray | float,
          t_s: float) -> np.ndarray:
    """Rays (unit dirs) that meet nothing solid (static or moving) before t_far."""
    if len(origins) == 0:
        return np.zeros(0, bool)
    t_far = np.broadcast_to(np.asarray(t_far, float), (len(origins),))
    free = ~env.solid.blocked(origins, dirs, t_far)
    if env.vehicles is not None and len(env.vehicles):
        lo, hi = env.vehicles.boxes_at(t_s)
        free &= ~np.isfinite(ray_box_hits(origins, dirs, lo, hi, t_far))
    return free


def simulate_receiver(nav: NavData, sats: np.ndarray, errors: SatelliteErrors, cfg: Gnss,
                      env: Environment, antenna_ecef: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                      clock: ClockModel, code_sigma_at_45_m: float, cn0_offset_db: float,
                      duration_s: float, rng: np.random.Generator,
                      progress: Callable[[int], None] | None = None) -> ReceiverTruth:
    """Simulate one receiver over the scenario.

    Parameters
    ----------
    nav : the broadcast ephemerides (truth orbits)
    sats : satellites that exist
    antenna_ecef : t_true_s (n,) -> (antenna ECEF (n, 3), antenna ECEF velocity (n, 3))
    clock : receiver clock model
    code_sigma_at_45_m : code noise at 45 dB-Hz; it scales with 10^((45 - C/N0) / 20)
    cn0_offset_db : added to the C/N0 model (a geodetic base antenna sees stronger signals)
    """
    start_week, start_tow = cfg.start_gps_week, cfg.start_tow_s
    n_ep = int(np.floor(duration_s * cfg.rate_hz + 1e-9)) + 1
    tags = np.arange(n_ep) / cfg.rate_hz
    clk, drift = clock_series(tags, clock, rng)
    t_true = tags - clk  # true time of each measurement (receiver tags run clk ahead)
    ant, ant_vel = antenna_ecef(t_true)
    frame = env.frame
    n_sat = sats.size
    sys_of = np.array([s[0] for s in sats])
    codes = np.array([SIGNAL_OF_SYSTEM[s][0] for s in sys_of])
    lam = C_M_S / np.array([FREQ_HZ[(s, SIGNAL_OF_SYSTEM[s][0][1])] for s in sys_of])
    iono_scale = (F_L1_HZ / (C_M_S / lam)) ** 2
    alpha, beta = nav.iono["GPS"]
    # Persistent per-satellite processes: diffuse tracking propensity, delays, losses.
    prop = rng.uniform(0, 1, n_sat)
    diffuse_excess = cfg.diffuse_excess_mean_m * rng.exponential(1.0, n_sat)
    refl_loss = rng.uniform(*cfg.reflection_loss_db, n_sat)
    diff_loss = rng.uniform(*cfg.diffuse_loss_db, n_sat)
    ambiguity = rng.integers(-500000, 500000, n_sat).astype(float)
    tracked_prev = np.zeros(n_sat, bool)
    excess_prev = np.zeros(n_sat)
    out = {k: [] for k in ("epoch", "sat", "pr", "phase", "dop", "cn0", "lli", "state", "excess", "mp")}
    rho_decay = np.exp(-1.0 / (20.0 * cfg.rate_hz))
    for k in range(n_ep):
        if progress is not None:
            progress(k)
        tk = float(t_true[k])
        week, tow = start_week, start_tow + tk
        a = ant[k]
        # Light-time iteration: the satellite state at the true transmit time.
        tau = np.full(n_sat, 0.075)
        for _ in range(3):
            st = satellite_states(nav, sats, week, tow - tau)
            rng_m, los = geometric_range_m(st.pos_ecef_m, a)
            tau = np.where(np.isfinite(rng_m), rng_m / C_M_S, 0.075)
        valid = st.valid
        az, el = azimuth_elevation(a, np.where(valid[:, None], st.pos_ecef_m, a + 1e7))
        vis = valid & (el >= np.deg2rad(cfg.elev_mask_deg))
        a_enu = frame.to_enu(a)
        s_enu = (st.pos_ecef_m - a) @ frame.R_enu_ecef.T
        s_enu /= np.linalg.norm(s_enu, axis=1, keepdims=True)
        blocked = np.zeros(n_sat, bool)
        leafy = np.zeros(n_sat, bool)
        refl_excess = np.full(n_sat, np.inf)
        vi = np.nonzero(vis)[0]
        if env.solid is not None and vi.size:
            origins = np.repeat(a_enu[None, :], vi.size, axis=0)
            blocked[vi] = ~_free(env, origins, s_enu[vi], np.inf, tk)
            if env.foliage is not None and env.foliage.mesh.n_triangles:
                leafy[vi] = env.foliage.blocked(origins, s_enu[vi])
            if env.walls is not None and len(env.walls):
                refl_excess[vi] = shortest_free_reflection(
                    a_enu, s_enu[vi], env.walls, cfg.max_reflection_distance_m,
                    lambda o, d, t_far, tk=tk: _free(env, o, d, t_far, tk))
        # Persistent propensity (AR(1), 20 s) decides which blocked-unreflected signals stay.
        prop = np.clip(rho_decay * prop + (1 - rho_decay) * rng.uniform(0, 1, n_sat), 0, 1)
        has_refl = np.isfinite(refl_excess)
        state = np.full(n_sat, "", dtype="<U14")
        state[vis & ~blocked] = LOS
        state[vis & blocked & has_refl] = NLOS_REFLECTED
        diff = vis & blocked & ~has_refl & (prop < cfg.diffuse_share)
        state[diff] = NLOS_DIFFUSE
        cn0 = (cfg.cn0_zenith_dbhz + cn0_offset_db - cfg.cn0_horizon_drop_db * (1 - np.sin(np.maximum(el, 0)))
               + cfg.cn0_noise_db * rng.standard_normal(n_sat))
        cn0 -= np.where(leafy & (state == LOS), cfg.foliage_loss_db, 0.0)
        cn0 -= np.where(state == NLOS_REFLECTED, refl_loss, 0.0)
        cn0 -= np.where(state == NLOS_DIFFUSE, diff_loss, 0.0)
        tracked = (state != "") & (cn0 >= cfg.tracking_threshold_dbhz)
        excess = np.where(state == NLOS_REFLECTED, refl_excess,
                          np.where(state == NLOS_DIFFUSE, 3.0 + diffuse_excess, 0.0))
        # Code multipath on LOS signals with a reflection: envelope of a narrow correlator.
        mp_amp = cfg.multipath_amplitude * 10 ** (-(refl_loss - cfg.reflection_loss_db[0]) / 20)
        mp = np.where((state == LOS) & has_refl,
                      mp_amp * np.minimum(np.where(has_refl, refl_excess, 0.0), cfg.multipath_max_m)
                      * np.cos(2 * np.pi * np.where(has_refl, refl_excess, 0.0) / lam), 0.0)
        ti = np.nonzero(tracked)[0]
        if ti.size:
            sat_clk = st.clk_s[ti] - group_delay_s(nav.eph, st.eph_index[ti], codes[ti])
            lat, lon, h = ecef_to_geodetic(a)
            iono = (errors.iono_factor(sats[ti]) * iono_scale[ti]
                    * klobuchar_delay_m(lat, lon, az[ti], el[ti], tow, alpha, beta))
            trop = errors.tropo_global * saastamoinen_delay_m(lat, h, el[ti])
            sis = errors.sisre_m(sats[ti], tk)
            sigma = code_sigma_at_45_m * 10 ** ((45.0 - cn0[ti]) / 20.0)
            common = rng_m[ti] + C_M_S * (clk[k] - sat_clk) + trop + sis
            pr = common + iono + excess[ti] + mp[ti] + sigma * rng.standard_normal(ti.size)
            new_arc = ~tracked_prev[ti]
            ambiguity[ti[new_arc]] = rng.integers(-500000, 500000, int(new_arc.sum()))
            phase = ((common - iono + excess[ti]) / lam[ti] + ambiguity[ti]
                     + cfg.phase_sigma_cyc * rng.standard_normal(ti.size))
            rate = np.einsum("ij,ij->i", los[ti], st.vel_ecef_m_s[ti] - ant_vel[k][None, :])
            exc_rate = np.where(new_arc, 0.0, (excess[ti] - excess_prev[ti]) * cfg.rate_hz)
            dop = (-(rate + C_M_S * (drift[k] - st.clk_drift_s_s[ti]) + exc_rate) / lam[ti]
                   + cfg.doppler_sigma_hz * rng.standard_normal(ti.size))
            out["epoch"].append(np.full(ti.size, k))
            out["sat"].append(sats[ti])
            out["pr"].append(pr)
            out["phase"].append(phase)
            out["dop"].append(dop)
            out["cn0"].append(cn0[ti])
            out["lli"].append(new_arc.astype(np.int8))
            out["state"].append(state[ti])
            out["excess"].append(excess[ti])
            out["mp"].append(mp[ti])
        tracked_prev = tracked
        excess_prev = excess
    cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in out.items()}
    return ReceiverTruth(tags, t_true, clk, ant, cat["epoch"].astype(np.int64),
                         cat["sat"].astype("<U3"), cat["pr"], cat["phase"], cat["dop"], cat["cn0"],
                         cat["lli"].astype(np.int8), cat["state"].astype("<U14"), cat["excess"],
                         cat["mp"])
