"""GNSS signal simulation: what a receiver in the true world tracks, and with which errors.

Per epoch and satellite (plane-wave geometry from the antenna), by ``gnss.signal_model``:

* ``received_power`` (``physics: current``): every path that reaches the antenna, with its power
  (``propagation``: the line of sight with roof-edge diffraction; single and double specular
  facade reflections with Fresnel coefficients of the wall's material for a right-hand circular
  wave and the antenna's gain for each hand; diffuse scattering, a persistent share of blocked
  signals), and what the tracking loops make of them (``tracking``: the DLL locks on the
  strongest path and stays on it while it is not clearly outdone; the other paths within a chip
  bend its code delay and carrier; C/N0 is the composite's; a signal below the tracking threshold
  is lost and re-acquired only after a while above the acquisition level). Tree crowns attenuate
  the direct path (C/N0 - ``foliage_loss_db``).
* ``shortest_path`` (wave 1, today's default): a blocked signal arrives by its shortest valid
  single reflection (C/N0 minus a drawn loss), else a share by a diffuse path; LOS signals with a
  valid reflection get code multipath from a fixed envelope.

Errors: Klobuchar ionosphere scaled by a true-vs-broadcast factor, Saastamoinen troposphere
scaled likewise, a signal-in-space range error per satellite (common to rover and base), the
receiver clock (bias, drift, random walk), C/N0-dependent code noise, carrier phase with an
integer ambiguity per tracking arc (a new arc when the loop jumps to another path), Doppler from
the range rate, the tracked path's excess rate and clock drift.

The pseudorange model is exactly the one the solvers invert (``gnss.geometry`` range with the
Sagnac term, satellite clock minus the broadcast group delay), plus the simulated errors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..citymodel.mesh import RayScene, Walls
from ..frames import EnuFrame, azimuth_elevation, ecef_to_geodetic
from ..gnss.atmosphere import klobuchar_delay_m, saastamoinen_delay_m
from ..gnss.constants import C_M_S, F_L1_HZ, FREQ_HZ
from ..gnss.ephemeris import group_delay_s, satellite_states
from ..gnss.geometry import geometric_range_m
from ..gnss.rinex.nav import NavData
from .propagation import Antenna, FacadeReflector, PathKind, Paths, line_of_sight, path_key
from .scenario import ClockModel, Gnss, SignalModel
from .tracking import LoopState, choose_paths, chip_length_m, dll_lock, update_loops
from .traffic import MovingVehicles, ray_box_hits

LOS, NLOS_REFLECTED, NLOS_DIFFUSE = "los", "nlos_reflected", "nlos_diffuse"
DIFFRACTED, NLOS_REFLECTED2 = "diffracted", "nlos_reflected2"
STATE_OF_KIND = {PathKind.LOS: LOS, PathKind.DIFFRACTED: DIFFRACTED, PathKind.REFLECTED: NLOS_REFLECTED,
                 PathKind.REFLECTED2: NLOS_REFLECTED2, PathKind.DIFFUSE: NLOS_DIFFUSE}
SIGNAL_OF_SYSTEM = {"G": ("C1C", "L1C", "D1C", "S1C"), "C": ("C2I", "L2I", "D2I", "S2I")}


@dataclass
class Environment:
    """What the signals meet (None members mean an open-sky receiver).

    ``wall_material`` : (n_walls,) :class:`propagation.Material` of each wall (the received-power
    model's reflection coefficients); None for the shortest-path model.
    """

    frame: EnuFrame
    solid: RayScene | None
    foliage: RayScene | None
    walls: Walls | None
    vehicles: MovingVehicles | None
    wall_material: np.ndarray | None = None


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
    state : (n,) the path the receiver tracks: 'los', 'diffracted' (line of sight blocked, bent
        over a roof edge), 'nlos_reflected' (one facade bounce), 'nlos_reflected2' (two),
        'nlos_diffuse'; everything but 'los' is NLOS
    excess_m : (n,) excess path of the tracked path (0 for LOS)
    multipath_m : (n,) code error of the tracking loop beyond the tracked path's excess (the
        other paths within a chip)
    los_blocked : (n,) whether the geometric line of sight is blocked
    path_cn0_dbhz : (n,) C/N0 the tracked path alone would give (the composite is ``cn0_dbhz``)
    n_paths : (n,) paths of the signal reaching the antenna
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
    los_blocked: np.ndarray
    path_cn0_dbhz: np.ndarray
    n_paths: np.ndarray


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


def facade_materials(world, shares: tuple[float, float, float], rng: np.random.Generator) -> np.ndarray:
    """(n_walls,) :class:`propagation.Material` of each wall of ``world`` (a ``city.TrueWorld``):
    one cladding per building (lot), glass / concrete / metal in the given shares."""
    p = np.asarray(shares, float)
    lots = int(world.building_of.max()) + 1 if world.building_of.size else 0
    per_lot = rng.choice(3, size=lots, p=p / p.sum()) if lots else np.zeros(0, int)
    owner = np.asarray(world.walls.owner, int)
    return per_lot[world.building_of[owner]] if owner.size else np.zeros(0, int)


def _hit(env: Environment, origins: np.ndarray, dirs: np.ndarray, t_s: float) -> np.ndarray:
    """Distance (m) to the first solid hit (static world or a moving vehicle) along each ray."""
    t = env.solid.cast(origins, dirs)[0] if env.solid is not None else np.full(len(origins), np.inf)
    t = np.where(t > 1e-3, t, np.inf)
    if env.vehicles is not None and len(env.vehicles):
        lo, hi = env.vehicles.boxes_at(t_s)
        t = np.minimum(t, ray_box_hits(origins, dirs, lo, hi))
    return t


@dataclass
class EpochSignals:
    """What the receiver tracks at one epoch, per satellite (n_sat,)."""

    state: np.ndarray       # '' where nothing is tracked
    cn0_dbhz: np.ndarray
    excess_m: np.ndarray    # the tracked path's excess
    multipath_m: np.ndarray  # the loop's code error beyond the tracked path's excess
    phase_err_cyc: np.ndarray
    slip: np.ndarray        # the loop jumped to another path (a new carrier arc)
    los_blocked: np.ndarray
    path_cn0_dbhz: np.ndarray
    n_paths: np.ndarray


class ShortestPathSignals:
    """The wave-1 rule (``signal_model: shortest_path``): a blocked signal is tracked by its
    shortest valid single reflection, else (a persistent share) by a diffuse path; C/N0 minus a
    drawn loss; code multipath on LOS signals with a reflection from a fixed envelope."""

    def __init__(self, cfg: Gnss, env: Environment, n_sat: int, lam: np.ndarray, rng: np.random.Generator) -> None:
        self.cfg, self.env, self.lam, self.rng = cfg, env, lam, rng
        self.prop = rng.uniform(0, 1, n_sat)
        self.diffuse_excess = cfg.diffuse_excess_mean_m * rng.exponential(1.0, n_sat)
        self.refl_loss = rng.uniform(*cfg.reflection_loss_db, n_sat)
        self.diff_loss = rng.uniform(*cfg.diffuse_loss_db, n_sat)
        self.rho_decay = np.exp(-1.0 / (20.0 * cfg.rate_hz))
        self.reflector = (FacadeReflector(env.walls, np.ones(len(env.walls), int), cfg.max_reflection_distance_m, 0.0)
                          if env.walls is not None and len(env.walls) else None)

    def epoch(self, k: int, tk: float, a_enu: np.ndarray, s_enu: np.ndarray, el: np.ndarray,
              vis: np.ndarray, cn0_clear: np.ndarray) -> EpochSignals:
        cfg, env, rng = self.cfg, self.env, self.rng
        n_sat = len(el)
        blocked = np.zeros(n_sat, bool)
        leafy = np.zeros(n_sat, bool)
        refl_excess = np.full(n_sat, np.inf)
        vi = np.nonzero(vis)[0]
        if env.solid is not None and vi.size:
            origins = np.repeat(a_enu[None, :], vi.size, axis=0)
            blocked[vi] = ~_free(env, origins, s_enu[vi], np.inf, tk)
            if env.foliage is not None and env.foliage.mesh.n_triangles:
                leafy[vi] = env.foliage.blocked(origins, s_enu[vi])
            if self.reflector is not None:
                p = self.reflector.single(a_enu, s_enu[vi], self.lam[vi],
                                           lambda o, d, t_far: _free(env, o, d, t_far, tk),
                                           np.ones(vi.size), np.zeros(vi.size))
                np.minimum.at(refl_excess, vi[p.sat], p.excess_m)
        # Persistent propensity (AR(1), 20 s) decides which blocked-unreflected signals stay.
        self.prop = np.clip(self.rho_decay * self.prop + (1 - self.rho_decay) * rng.uniform(0, 1, n_sat), 0, 1)
        has_refl = np.isfinite(refl_excess)
        state = np.full(n_sat, "", dtype="<U15")
        state[vis & ~blocked] = LOS
        state[vis & blocked & has_refl] = NLOS_REFLECTED
        state[vis & blocked & ~has_refl & (self.prop < cfg.diffuse_share)] = NLOS_DIFFUSE
        cn0 = cn0_clear + cfg.cn0_noise_db * rng.standard_normal(n_sat)
        cn0 -= np.where(leafy & (state == LOS), cfg.foliage_loss_db, 0.0)
        cn0 -= np.where(state == NLOS_REFLECTED, self.refl_loss, 0.0)
        cn0 -= np.where(state == NLOS_DIFFUSE, self.diff_loss, 0.0)
        state[cn0 < cfg.tracking_threshold_dbhz] = ""
        excess = np.where(state == NLOS_REFLECTED, refl_excess,
                          np.where(state == NLOS_DIFFUSE, 3.0 + self.diffuse_excess, 0.0))
        mp_amp = cfg.multipath_amplitude * 10 ** (-(self.refl_loss - cfg.reflection_loss_db[0]) / 20)
        r = np.where(has_refl, refl_excess, 0.0)
        mp = np.where((state == LOS) & has_refl,
                      mp_amp * np.minimum(r, cfg.multipath_max_m) * np.cos(2 * np.pi * r / self.lam), 0.0)
        z = np.zeros(n_sat)
        return EpochSignals(state, cn0, excess, mp, z, np.zeros(n_sat, bool), blocked, cn0,
                            (vis & ~blocked).astype(int) + (vis & has_refl) + (state == NLOS_DIFFUSE))


class ReceivedPowerSignals:
    """The received-power model (``signal_model: received_power``): every path with its power
    (``propagation``), the tracking loops' choice and code delay (``tracking``)."""

    def __init__(self, cfg: Gnss, env: Environment, sats: np.ndarray, lam: np.ndarray,
                 cn0_offset_db: float, rng: np.random.Generator) -> None:
        self.cfg, self.env, self.lam, self.rng = cfg, env, lam, rng
        n_sat = sats.size
        self.antenna = Antenna(cfg.cn0_horizon_drop_db, *cfg.antenna_xpd_db)
        self.chip_m = chip_length_m(sats)
        self.ref_dbhz = cfg.cn0_zenith_dbhz + cn0_offset_db
        self.prop = rng.uniform(0, 1, n_sat)
        self.diffuse_excess = cfg.diffuse_excess_mean_m * rng.exponential(1.0, n_sat)
        self.diff_loss = rng.uniform(*cfg.scatter_loss_db, n_sat)
        self.diffuse_phase = rng.uniform(0, 2 * np.pi, n_sat)
        self.rho_decay = np.exp(-1.0 / (20.0 * cfg.rate_hz))
        self.loops = LoopState.empty(n_sat)
        self.first = True
        self.reflector = None
        if env.walls is not None and len(env.walls) and env.solid is not None:
            material = env.wall_material if env.wall_material is not None else np.ones(len(env.walls), int)
            self.reflector = FacadeReflector(env.walls, material, cfg.max_reflection_distance_m,
                                             cfg.max_double_reflection_distance_m)

    def epoch(self, k: int, tk: float, a_enu: np.ndarray, s_enu: np.ndarray, el: np.ndarray,
              vis: np.ndarray, cn0_clear: np.ndarray) -> EpochSignals:
        cfg, env, rng = self.cfg, self.env, self.rng
        n_sat = len(el)
        vi = np.nonzero(vis)[0]
        self.prop = np.clip(self.rho_decay * self.prop + (1 - self.rho_decay) * rng.uniform(0, 1, n_sat), 0, 1)
        cn0_noise = cfg.cn0_noise_db * rng.standard_normal(n_sat)
        blocked = np.zeros(n_sat, bool)
        parts: list[Paths] = []
        if vi.size:
            los, blocked_v = line_of_sight(a_enu, s_enu[vi], el[vi], self.lam[vi], self.antenna,
                                           lambda o, d: _hit(env, o, d, tk))
            blocked[vi] = blocked_v
            if env.foliage is not None and env.foliage.mesh.n_triangles and los.sat.size:
                o = np.repeat(a_enu[None, :], los.sat.size, axis=0)
                leafy = env.foliage.blocked(o, s_enu[vi[los.sat]])
                los.amp = los.amp * np.where(leafy, 10 ** (-cfg.foliage_loss_db / 20.0), 1.0)
            parts.append(los)
            if self.reflector is not None:
                parts.append(self.reflector.paths(a_enu, s_enu[vi], el[vi], self.lam[vi], self.antenna,
                                                  lambda o, d, t_far: _free(env, o, d, t_far, tk)))
            dif = np.nonzero(blocked_v & (self.prop[vi] < cfg.diffuse_share))[0]
            if dif.size:
                g_r, _ = self.antenna.amplitudes(el[vi[dif]])
                amp = g_r * 10 ** (-self.diff_loss[vi[dif]] / 20.0) * np.exp(1j * self.diffuse_phase[vi[dif]])
                parts.append(Paths(dif, np.full(dif.size, int(PathKind.DIFFUSE)),
                                   3.0 + self.diffuse_excess[vi[dif]], amp,
                                   np.full(dif.size, path_key(PathKind.DIFFUSE))))
        p = Paths.concat(parts)
        sat = vi[p.sat] if p.sat.size else p.sat
        power = np.abs(p.amp) ** 2
        chosen, jumped = choose_paths(self.loops, n_sat, sat, p.key, power, cfg.switch_margin_db)
        n_paths = np.bincount(sat, minlength=n_sat) if sat.size else np.zeros(n_sat, int)
        # Each satellite's paths padded into rows for the correlator model.
        have = np.nonzero(chosen >= 0)[0]
        width = int(n_paths.max()) if have.size else 0
        delay = np.zeros((have.size, max(width, 1)))
        phasor = np.zeros((have.size, max(width, 1)), complex)
        locked = np.zeros(have.size, int)
        row_of = np.full(n_sat, -1)
        row_of[have] = np.arange(have.size)
        col = np.zeros(n_sat, int)
        for i in np.nonzero(row_of[sat] >= 0)[0] if sat.size else []:
            r = row_of[sat[i]]
            c = col[sat[i]]
            delay[r, c] = p.excess_m[i]
            phasor[r, c] = p.amp[i] * np.exp(-2j * np.pi * p.excess_m[i] / self.lam[sat[i]])
            if chosen[sat[i]] == i:
                locked[r] = c
            col[sat[i]] += 1
        state = np.full(n_sat, "", dtype="<U15")
        cn0 = np.full(n_sat, -np.inf)
        path_cn0 = np.full(n_sat, -np.inf)
        excess = np.zeros(n_sat)
        mp = np.zeros(n_sat)
        phase_err = np.zeros(n_sat)
        if have.size:
            tau, prompt = dll_lock(delay, phasor, locked, self.chip_m[have], cfg.correlator_spacing_chips)
            rows = np.arange(have.size)
            own = phasor[rows, locked]
            cn0[have] = self.ref_dbhz + 20 * np.log10(np.maximum(np.abs(prompt), 1e-12)) + cn0_noise[have]
            path_cn0[have] = self.ref_dbhz + 20 * np.log10(np.maximum(np.abs(own), 1e-12)) + cn0_noise[have]
            excess[have] = delay[rows, locked]
            mp[have] = tau - delay[rows, locked]
            phase_err[have] = np.angle(prompt / own) / (2 * np.pi)
            state[have] = [STATE_OF_KIND[PathKind(int(p.kind[chosen[s]]))] for s in have]
        key = np.where(chosen >= 0, p.key[np.maximum(chosen, 0)], -1) if p.key.size else np.full(n_sat, -1)
        tracking, start = update_loops(self.loops, cn0, key, cfg.tracking_threshold_dbhz,
                                       cfg.acquisition_margin_db, cfg.reacquisition_s, 1.0 / cfg.rate_hz,
                                       self.first)
        self.first = False
        slip = tracking & (jumped | start)
        state[~tracking] = ""
        return EpochSignals(state, cn0, excess, mp, phase_err, slip, blocked, path_cn0, n_paths)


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
    if SignalModel(cfg.signal_model) == SignalModel.SHORTEST_PATH:
        model: ShortestPathSignals | ReceivedPowerSignals = ShortestPathSignals(cfg, env, n_sat, lam, rng)
    else:
        model = ReceivedPowerSignals(cfg, env, sats, lam, cn0_offset_db, rng)
    ambiguity = rng.integers(-500000, 500000, n_sat).astype(float)
    tracked_prev = np.zeros(n_sat, bool)
    excess_prev = np.zeros(n_sat)
    out = {k: [] for k in ("epoch", "sat", "pr", "phase", "dop", "cn0", "lli", "state", "excess", "mp",
                           "blocked", "path_cn0", "n_paths")}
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
        cn0_clear = (cfg.cn0_zenith_dbhz + cn0_offset_db
                     - cfg.cn0_horizon_drop_db * (1 - np.sin(np.maximum(el, 0))))
        sig = model.epoch(k, tk, a_enu, s_enu, el, vis, cn0_clear)
        tracked = sig.state != ""
        ti = np.nonzero(tracked)[0]
        if ti.size:
            cn0 = sig.cn0_dbhz
            sat_clk = st.clk_s[ti] - group_delay_s(nav.eph, st.eph_index[ti], codes[ti])
            lat, lon, h = ecef_to_geodetic(a)
            iono = (errors.iono_factor(sats[ti]) * iono_scale[ti]
                    * klobuchar_delay_m(lat, lon, az[ti], el[ti], tow, alpha, beta))
            trop = errors.tropo_global * saastamoinen_delay_m(lat, h, el[ti])
            sis = errors.sisre_m(sats[ti], tk)
            sigma = code_sigma_at_45_m * 10 ** ((45.0 - cn0[ti]) / 20.0)
            common = rng_m[ti] + C_M_S * (clk[k] - sat_clk) + trop + sis
            pr = common + iono + sig.excess_m[ti] + sig.multipath_m[ti] + sigma * rng.standard_normal(ti.size)
            new_arc = ~tracked_prev[ti] | sig.slip[ti]
            ambiguity[ti[new_arc]] = rng.integers(-500000, 500000, int(new_arc.sum()))
            phase = ((common - iono + sig.excess_m[ti]) / lam[ti] + sig.phase_err_cyc[ti] + ambiguity[ti]
                     + cfg.phase_sigma_cyc * rng.standard_normal(ti.size))
            rate = np.einsum("ij,ij->i", los[ti], st.vel_ecef_m_s[ti] - ant_vel[k][None, :])
            exc_rate = np.where(new_arc, 0.0, (sig.excess_m[ti] - excess_prev[ti]) * cfg.rate_hz)
            dop = (-(rate + C_M_S * (drift[k] - st.clk_drift_s_s[ti]) + exc_rate) / lam[ti]
                   + cfg.doppler_sigma_hz * rng.standard_normal(ti.size))
            out["epoch"].append(np.full(ti.size, k))
            out["sat"].append(sats[ti])
            out["pr"].append(pr)
            out["phase"].append(phase)
            out["dop"].append(dop)
            out["cn0"].append(cn0[ti])
            out["lli"].append(new_arc.astype(np.int8))
            out["state"].append(sig.state[ti])
            out["excess"].append(sig.excess_m[ti])
            out["mp"].append(sig.multipath_m[ti])
            out["blocked"].append(sig.los_blocked[ti])
            out["path_cn0"].append(sig.path_cn0_dbhz[ti])
            out["n_paths"].append(sig.n_paths[ti])
        tracked_prev = tracked
        excess_prev = sig.excess_m
    cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in out.items()}
    return ReceiverTruth(tags, t_true, clk, ant, cat["epoch"].astype(np.int64),
                         cat["sat"].astype("<U3"), cat["pr"], cat["phase"], cat["dop"], cat["cn0"],
                         cat["lli"].astype(np.int8), cat["state"].astype("<U15"), cat["excess"],
                         cat["mp"], cat["blocked"].astype(bool), cat["path_cn0"],
                         cat["n_paths"].astype(np.int64))
