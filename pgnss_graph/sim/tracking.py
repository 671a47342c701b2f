"""What a receiver's tracking loops make of the paths that reach its antenna (DESIGN 12).

* **Code (DLL).** The correlator output is the sum over paths of amplitude x carrier phasor x
  the code's triangular autocorrelation (one chip wide each side: 293 m for GPS C/A, 147 m for
  BeiDou B1I). A non-coherent early-minus-late power discriminator with a chosen correlator
  spacing settles where |R(tau - D/2)|^2 = |R(tau + D/2)|^2 next to the peak of the path it is
  locked on: with the line of sight and reflections within a chip this is code multipath; with
  the line of sight blocked it is the locked reflection (plus the others).
* **Which path.** At acquisition the strongest path; afterwards the loop stays on its path while
  that is no more than ``switch_margin_db`` weaker than the strongest (a tracking loop follows its
  own peak), else it jumps to the strongest: a cycle slip and a new carrier arc.
* **Carrier and C/N0.** The carrier phase follows the locked path plus the composite's phase
  error; C/N0 follows the composite prompt power. A signal whose C/N0 falls below the tracking
  threshold is lost, and is re-acquired only after ``reacquisition_s`` above the threshold plus
  ``acquisition_margin_db``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..gnss.constants import C_M_S

CHIP_RATE_HZ = {"G": 1.023e6, "C": 2.046e6}


def chip_length_m(systems: np.ndarray) -> np.ndarray:
    """(n,) code chip length (m) of each satellite's signal (GPS L1 C/A, BeiDou B1I)."""
    return np.array([C_M_S / CHIP_RATE_HZ[str(s)[0]] for s in systems], float)


def correlation(tau_m: np.ndarray, delay_m: np.ndarray, phasor: np.ndarray, chip_m: np.ndarray) -> np.ndarray:
    """Composite correlator output at code delays tau.

    Parameters
    ----------
    tau_m : (n, g) delays at which the replica is placed, metres of excess path
    delay_m, phasor : (n, p) path delays (m) and complex amplitudes incl. carrier phase (0 for
        padding)
    chip_m : (n,) chip length

    Returns
    -------
    (n, g) complex: sum_k phasor_k max(0, 1 - |tau - delay_k| / chip)
    """
    x = np.abs(tau_m[:, :, None] - delay_m[:, None, :]) / chip_m[:, None, None]
    return np.einsum("ngp,np->ng", np.maximum(0.0, 1.0 - x), phasor)


def dll_lock(delay_m: np.ndarray, phasor: np.ndarray, locked: np.ndarray, chip_m: np.ndarray,
             spacing_chips: float, n_grid: int = 161) -> tuple[np.ndarray, np.ndarray]:
    """Where an early-minus-late power DLL locked on path ``locked`` settles.

    Parameters
    ----------
    delay_m, phasor : (n, p) paths of each signal (padding: phasor 0)
    locked : (n,) column of the path each loop follows
    chip_m : (n,) chip length (m);  spacing_chips : early-late spacing in chips

    Returns
    -------
    tau_m : (n,) tracked delay (m of excess path); tau - delay of the locked path is the code
        multipath error
    prompt : (n,) complex composite correlator output at tau
    """
    n = delay_m.shape[0]
    rows = np.arange(n)
    d0 = delay_m[rows, locked]
    half = 0.5 * spacing_chips * chip_m

    def disc(tau: np.ndarray) -> np.ndarray:
        e = correlation(tau - half[:, None], delay_m, phasor, chip_m)
        late = correlation(tau + half[:, None], delay_m, phasor, chip_m)
        return np.abs(e) ** 2 - np.abs(late) ** 2

    off = np.linspace(-1.0, 1.0, n_grid)
    grid = d0[:, None] + off[None, :] * chip_m[:, None]
    dv = disc(grid)
    # Stable lock points: the discriminator rises through zero. The one nearest the path's own
    # delay is where the loop, pulled from that peak, comes to rest.
    up = (dv[:, :-1] < 0) & (dv[:, 1:] >= 0)
    mid = 0.5 * (grid[:, :-1] + grid[:, 1:])
    dist = np.where(up, np.abs(mid - d0[:, None]), np.inf)
    j = np.argmin(dist, axis=1)
    lo, hi = grid[rows, j], grid[rows, j + 1]
    found = np.isfinite(dist[rows, j])
    for _ in range(30):
        m = 0.5 * (lo + hi)
        neg = disc(m[:, None])[:, 0] < 0
        lo, hi = np.where(neg, m, lo), np.where(neg, hi, m)
    tau = np.where(found, 0.5 * (lo + hi), d0)
    prompt = correlation(tau[:, None], delay_m, phasor, chip_m)[:, 0]
    return tau, prompt


@dataclass
class LoopState:
    """Per-satellite tracking state carried between epochs."""

    key: np.ndarray        # (n_sat,) identity of the locked path, -1 when not tracking
    tracking: np.ndarray   # (n_sat,) bool
    above_s: np.ndarray    # (n_sat,) seconds the signal has been strong enough to acquire

    @staticmethod
    def empty(n_sat: int) -> "LoopState":
        return LoopState(np.full(n_sat, -1, np.int64), np.zeros(n_sat, bool), np.zeros(n_sat))


def choose_paths(state: LoopState, n_sat: int, sat: np.ndarray, key: np.ndarray, power: np.ndarray,
                 switch_margin_db: float) -> tuple[np.ndarray, np.ndarray]:
    """Index (into the epoch's paths) of the path each satellite's loop follows, -1 where it has
    none, and whether that is a jump from the path it followed before.

    Parameters
    ----------
    sat, key, power : (m,) the epoch's paths: satellite, identity, |amplitude|^2
    """
    best = np.full(n_sat, -1)
    best_pow = np.full(n_sat, -np.inf)
    for i in np.argsort(power):  # ascending: the strongest of each satellite is written last
        best[sat[i]], best_pow[sat[i]] = i, power[i]
    keep = np.full(n_sat, -1)
    same = np.nonzero(key == state.key[sat])[0]
    keep[sat[same]] = same
    ok = (keep >= 0) & state.tracking
    ok[ok] &= power[keep[ok]] >= best_pow[ok] * 10 ** (-switch_margin_db / 10.0)
    chosen = np.where(ok, keep, best)
    jumped = state.tracking & ~ok & (chosen >= 0)
    return chosen, jumped


def update_loops(loops: LoopState, cn0_dbhz: np.ndarray, key: np.ndarray, threshold_dbhz: float,
                 acquisition_margin_db: float, reacquisition_s: float, dt_s: float,
                 first: bool) -> tuple[np.ndarray, np.ndarray]:
    """Advance the loops by one epoch of ``dt_s`` (in place).

    A tracked signal stays tracked while its C/N0 >= the threshold; a lost one is acquired again
    once it has been ``acquisition_margin_db`` above the threshold for ``reacquisition_s`` (at
    the first epoch, warm start: at once).

    Returns
    -------
    tracking : (n_sat,) tracked at this epoch;  started : (n_sat,) acquired at this epoch
    """
    acq = cn0_dbhz >= threshold_dbhz + acquisition_margin_db
    # above_s includes this epoch: the time since the signal came back is above_s - dt.
    loops.above_s = np.where(acq, loops.above_s + dt_s, 0.0)
    keep = loops.tracking & (cn0_dbhz >= threshold_dbhz)
    started = ~loops.tracking & acq & (first | (loops.above_s - dt_s >= reacquisition_s - 1e-9))
    tracking = keep | started
    loops.tracking = tracking
    loops.key = np.where(tracking, key, -1)
    return tracking, started
