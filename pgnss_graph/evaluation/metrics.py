"""Errors of an estimated trajectory against ground truth (core maths, no I/O).

Evaluation epochs are the ground-truth epochs inside the estimate's time span (for a static
truth point: every estimate epoch). Each is matched to the estimate row nearest in time (within
``max_dt_s``); the truth is interpolated to that row's exact time, so a solution tagged at
12:00:00.003 is compared with where the antenna was at 12:00:00.003. Availability is the share
of evaluation epochs with an available solution, so estimates that drop epochs (RTKLIB's
``.pos`` omits them) are charged for it.

Errors are in the local ENU frame of the true point: horizontal = hypot(east, north),
vertical = |up|.

A run's figures (``metrics.json``, the README's tables) are those of the GNSS fixes: a state a
navigator predicted through an outage (status ``predicted``, no measurement) counts as no
solution there and is summarised on its own (:func:`fixes_of`; ``evaluate(..., fixes_only=True)``
gives the run's figure).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..frames import enu_errors
from .trajectory_io import Trajectory


@dataclass
class ErrorStats:
    """Summary errors in metres (``h_*`` horizontal, ``v_*`` vertical), availability in [0, 1]."""

    h_mean_m: float
    h_std_m: float
    h_rms_m: float
    h_p50_m: float
    h_p95_m: float
    h_max_m: float
    v_mean_m: float
    v_std_m: float
    v_rms_m: float
    v_p50_m: float
    v_p95_m: float
    v_max_m: float
    availability: float
    n_epochs: int
    n_available: int

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass
class MatchedErrors:
    """Per evaluation epoch: time, ENU error (NaN where no solution), availability."""

    t_gps_s: np.ndarray
    err_enu_m: np.ndarray
    available: np.ndarray

    @property
    def horizontal_m(self) -> np.ndarray:
        return np.hypot(self.err_enu_m[:, 0], self.err_enu_m[:, 1])

    @property
    def vertical_m(self) -> np.ndarray:
        return np.abs(self.err_enu_m[:, 2])


def interp_truth(truth: Trajectory, t: np.ndarray, max_gap_s: float) -> np.ndarray:
    """Truth positions at times t (linear interpolation), NaN where truth has a gap."""
    tt = truth.t_gps_s
    ok = truth.available
    tt, pp = tt[ok], truth.pos_ecef_m[ok]
    order = np.argsort(tt)
    tt, pp = tt[order], pp[order]
    out = np.full((t.size, 3), np.nan)
    if tt.size == 0:
        return out
    j = np.searchsorted(tt, t)
    exact = (j < tt.size) & (np.abs(tt[np.minimum(j, tt.size - 1)] - t) < 1e-6)
    out[exact] = pp[j[exact]]
    # Just outside the first/last truth epoch (a solution tagged by an estimated clock can sit
    # nanoseconds to milliseconds beyond it): extrapolate linearly over at most 10 ms.
    before = ~exact & (j == 0) & (tt[0] - t < 0.01)
    after = ~exact & (j == tt.size) & (t - tt[-1] < 0.01)
    if tt.size > 1:
        v0 = (pp[1] - pp[0]) / (tt[1] - tt[0])
        v1 = (pp[-1] - pp[-2]) / (tt[-1] - tt[-2])
        out[before] = pp[0] + (t[before] - tt[0])[:, None] * v0
        out[after] = pp[-1] + (t[after] - tt[-1])[:, None] * v1
    inner = ~exact & (j > 0) & (j < tt.size)
    j0, j1 = j[inner] - 1, j[inner]
    gap = tt[j1] - tt[j0]
    good = gap <= max_gap_s
    a = ((t[inner] - tt[j0]) / gap)[:, None]
    vals = pp[j0] + a * (pp[j1] - pp[j0])
    sub = np.full((inner.sum(), 3), np.nan)
    sub[good] = vals[good]
    out[inner] = sub
    return out


def match(estimate: Trajectory, truth: Trajectory, max_dt_s: float | None = None) -> MatchedErrors:
    """Pair estimate rows with truth epochs and compute ENU errors (see module docstring)."""
    if truth.static:
        ref = np.broadcast_to(truth.pos_ecef_m[0], estimate.pos_ecef_m.shape)
        err = np.full(estimate.pos_ecef_m.shape, np.nan)
        a = estimate.available
        if np.any(a):
            err[a] = enu_errors(estimate.pos_ecef_m[a], ref[a])
        return MatchedErrors(estimate.t_gps_s.copy(), err, a.copy())
    tt = np.sort(truth.t_gps_s[truth.available])
    if tt.size == 0 or len(estimate) == 0:
        return MatchedErrors(np.zeros(0), np.zeros((0, 3)), np.zeros(0, bool))
    dt_truth = float(np.median(np.diff(tt))) if tt.size > 1 else 1.0
    te = estimate.t_gps_s
    if max_dt_s is None:
        dt_est = float(np.median(np.diff(np.sort(te)))) if te.size > 1 else dt_truth
        max_dt_s = 0.5 * max(dt_truth, dt_est)
    lo, hi = te.min() - max_dt_s, te.max() + max_dt_s
    t_eval = tt[(tt >= lo) & (tt <= hi)]
    order = np.argsort(te)
    te_s = te[order]
    j = np.clip(np.searchsorted(te_s, t_eval), 1, te_s.size - 1) if te_s.size > 1 else np.zeros(t_eval.size, int)
    if te_s.size > 1:
        j = np.where(np.abs(te_s[j - 1] - t_eval) <= np.abs(te_s[j] - t_eval), j - 1, j)
    rows = order[j]
    close = np.abs(te[rows] - t_eval) <= max_dt_s
    avail = close & estimate.available[rows]
    err = np.full((t_eval.size, 3), np.nan)
    if np.any(avail):
        ref = interp_truth(truth, te[rows[avail]], max_gap_s=2.5 * dt_truth)
        good = np.isfinite(ref).all(axis=1)
        e = np.full((avail.sum(), 3), np.nan)
        e[good] = enu_errors(estimate.pos_ecef_m[rows[avail]][good], ref[good])
        err[avail] = e
        avail[np.nonzero(avail)[0][~good]] = False
    return MatchedErrors(t_eval, err, avail)


def error_stats(m: MatchedErrors) -> ErrorStats:
    """Summary statistics of matched errors (NaN statistics when nothing is available)."""
    h = m.horizontal_m[m.available]
    v = m.vertical_m[m.available]
    n = int(m.available.size)

    def s(x: np.ndarray, f) -> float:
        return float(f(x)) if x.size else float("nan")

    return ErrorStats(
        h_mean_m=s(h, np.mean), h_std_m=s(h, np.std), h_rms_m=s(h, lambda x: np.sqrt(np.mean(x**2))),
        h_p50_m=s(h, np.median), h_p95_m=s(h, lambda x: np.percentile(x, 95)), h_max_m=s(h, np.max),
        v_mean_m=s(v, np.mean), v_std_m=s(v, np.std), v_rms_m=s(v, lambda x: np.sqrt(np.mean(x**2))),
        v_p50_m=s(v, np.median), v_p95_m=s(v, lambda x: np.percentile(x, 95)), v_max_m=s(v, np.max),
        availability=float(np.mean(m.available)) if n else 0.0, n_epochs=n,
        n_available=int(m.available.sum()))


def fixes_of(tr: Trajectory, predicted: bool = False) -> Trajectory:
    """``tr`` with the states predicted through an outage (status ``predicted``) marked
    unavailable; ``predicted=True``: the other way round, only those (a shallow copy)."""
    import dataclasses

    pred = tr.status_words() == "predicted"
    return dataclasses.replace(tr, available=np.asarray(tr.available, bool) & (pred if predicted else ~pred))


def evaluate(estimate: Trajectory, truth: Trajectory, max_dt_s: float | None = None,
             fixes_only: bool = False) -> ErrorStats:
    """Match and summarise in one call; ``fixes_only``: as a run's ``metrics.json`` counts, with
    the states predicted through an outage counted as no solution (module docstring)."""
    return error_stats(match(fixes_of(estimate) if fixes_only else estimate, truth, max_dt_s))


def epoch_error_table(matched: dict[str, MatchedErrors]) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Every trajectory's horizontal error on one time base: the union of their evaluation epochs.

    Returns
    -------
    t_gps_s : (n,) evaluation epochs (truth times), ascending;  names : the trajectories
    h_err_m : (n, len(names)) horizontal error, metres; NaN where a trajectory has no solution
        (or does not reach that epoch)
    """
    names = list(matched)
    t = np.unique(np.concatenate([m.t_gps_s for m in matched.values()])) if names else np.zeros(0)
    H = np.full((t.size, len(names)), np.nan)
    for j, name in enumerate(names):
        m = matched[name]
        if m.t_gps_s.size == 0:
            continue
        i = np.searchsorted(t, m.t_gps_s)
        h = m.horizontal_m
        H[i, j] = np.where(m.available, h, np.nan)
    return t, names, H


def common_epoch_means(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray],
                       tol_s: float = 1e-3) -> tuple[float, float, int]:
    """Mean horizontal errors of two trajectories on the epochs both have a solution for.

    ``a``, ``b``: (t_gps_s (n,), h_err_m (n,)) each (NaN: no solution). Returns (mean a, mean b,
    number of common epochs); NaN means when there is none. What a like-for-like comparison needs
    when one estimator starts later (a filter's static start) or drops epochs the other keeps:
    each one's own mean is then over different, differently hard epochs.
    """
    ta, ha = (np.asarray(v, float) for v in a)
    tb, hb = (np.asarray(v, float) for v in b)
    ka, kb = np.round(ta / tol_s).astype(np.int64), np.round(tb / tol_s).astype(np.int64)
    _, ia, ib = np.intersect1d(ka, kb, return_indices=True)
    ok = np.isfinite(ha[ia]) & np.isfinite(hb[ib])
    n = int(ok.sum())
    if n == 0:
        return float("nan"), float("nan"), 0
    return float(ha[ia][ok].mean()), float(hb[ib][ok].mean()), n
