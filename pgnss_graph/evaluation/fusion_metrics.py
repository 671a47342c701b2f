"""Errors of the LiDAR front end against ground truth: city-model matches and odometry.

Core maths, no I/O. Ground truth is the antenna trajectory (any format ``read_trajectory``
reads); body positions are obtained by removing the lever arm rotated with the estimated
attitude (an attitude error of 1 deg moves a 1 m lever arm by 1.7 cm, far below the metre-level
match errors being checked).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frames import EnuFrame
from .consistency import nees, nees_band
from .metrics import interp_truth
from .trajectory_io import Trajectory


def truth_body_enu(truth: Trajectory, t_s: np.ndarray, frame: EnuFrame, R_enu_body: np.ndarray,
                   lever_arm_m: np.ndarray) -> np.ndarray:
    """(n, 3) true body positions (ENU of ``frame``, m) at times ``t_s`` (GPS s); NaN rows where
    the truth has no sample within 2.5 of its own intervals.

    ``R_enu_body`` (n, 3, 3): attitude used to move the antenna truth to the body origin.
    """
    t = np.asarray(t_s, float)
    if truth.static:
        ant = np.broadcast_to(truth.pos_ecef_m[0], (t.size, 3))
    else:
        tt = np.sort(truth.t_gps_s[truth.available])
        dt = float(np.median(np.diff(tt))) if tt.size > 1 else 1.0
        ant = interp_truth(truth, t, max_gap_s=2.5 * dt)
    return frame.to_enu(ant) - np.einsum("nij,j->ni", R_enu_body, np.asarray(lever_arm_m, float))


@dataclass
class MatchErrors:
    """City-model match errors at the epochs where a match was attempted.

    Attributes
    ----------
    k : (m,) epoch indices;  t_s : (m,) GPS seconds;  ok : (m,) passed the gates
    err_enu_m : (m, 3) matched minus true body position, ENU metres
    cov_enu_m2 : (m, 3, 3) stated covariance;  info_map : (m, 3, 3) raw feature information
    nees : (m,) err^T cov^-1 err (NaN where the covariance is not finite)
    """

    k: np.ndarray
    t_s: np.ndarray
    ok: np.ndarray
    err_enu_m: np.ndarray
    cov_enu_m2: np.ndarray
    info_map: np.ndarray
    nees: np.ndarray

    @property
    def usable(self) -> np.ndarray:
        """Accepted matches with a finite error and covariance."""
        return self.ok & np.isfinite(self.err_enu_m).all(axis=1) & np.isfinite(self.nees)


def match_errors(priors: dict, t_ep_s: np.ndarray, truth_body_enu_m: np.ndarray) -> MatchErrors:
    """Errors of the matches ``priors`` ({k: PriorMatch}) against true body positions (n, 3) at
    the epochs ``t_ep_s`` (n,)."""
    ks = np.array(sorted(priors), int)
    m = ks.size
    err = np.full((m, 3), np.nan)
    cov = np.full((m, 3, 3), np.nan)
    info = np.zeros((m, 3, 3))
    ok = np.zeros(m, bool)
    for i, k in enumerate(ks):
        pm = priors[int(k)]
        ok[i] = pm.ok
        err[i] = pm.p_body_enu_m - truth_body_enu_m[k]
        cov[i] = pm.cov_enu_m2
        info[i] = pm.info_map
    v = np.full(m, np.nan)
    good = np.isfinite(err).all(axis=1) & np.isfinite(cov).all(axis=(1, 2))
    if np.any(good):
        v[good] = nees(err[good], cov[good])
    return MatchErrors(ks, np.asarray(t_ep_s, float)[ks] if m else np.zeros(0), ok, err, cov, info, v)


def match_summary(me: MatchErrors, level: float = 0.95) -> dict:
    """JSON-ready summary: counts, horizontal error of accepted matches, time-average NEES of
    the accepted matches with its chi-square band (3 dof), and the share of matches whose true
    position falls inside the stated 95 % ellipsoid (expected 0.95)."""
    from scipy.stats import chi2

    u = me.usable
    out: dict = {"n_attempted": int(me.k.size), "n_accepted": int(me.ok.sum()), "n_evaluated": int(u.sum())}
    if not np.any(u):
        out.update({"nees_mean": None, "nees_band_95": None, "nees_consistent": None})
        return out
    h = np.hypot(me.err_enu_m[u, 0], me.err_enu_m[u, 1])
    lo, hi = nees_band(int(u.sum()), 3, level)
    mean = float(np.mean(me.nees[u]))
    out.update({
        "h_err_mean_m": round(float(np.mean(h)), 3), "h_err_p95_m": round(float(np.percentile(h, 95)), 3),
        "v_err_rms_m": round(float(np.sqrt(np.mean(me.err_enu_m[u, 2] ** 2))), 3),
        "nees_mean": round(mean, 3), "nees_band_95": [round(lo, 3), round(hi, 3)],
        "nees_consistent": bool(lo <= mean <= hi),
        "inside_95_ellipsoid": round(float(np.mean(me.nees[u] <= chi2.ppf(0.95, 3))), 3),
        "sigma_h_median_m": round(float(np.median(np.sqrt(0.5 * (me.cov_enu_m2[u, 0, 0]
                                                                 + me.cov_enu_m2[u, 1, 1])))), 3),
    })
    return out


def odometry_errors(rel: list, truth_body_enu_m: np.ndarray, R_enu_body: np.ndarray) -> dict:
    """Errors of the relative poses ``rel`` (RelativePose list, body frame) against the truth.

    Per interval: the true relative translation is R_i^T (p_j - p_i), with the estimated
    attitude R_i (its error rotates a 7 m step by about 1 mm per 0.01 deg). Drift: each
    uninterrupted chain of relative poses is composed from the true position and the estimated
    attitude at its start (odometry alone after that, so rotation errors compound as they do in
    dead reckoning); the end-point error over the distance travelled, 3-D and horizontal.
    """
    import gtsam

    chains: list[list] = []
    for r in rel:
        if chains and chains[-1][-1].k == r.k_prev:
            chains[-1].append(r)
        else:
            chains.append([r])
    d_err, dists, ends = [], [], []
    for ch in chains:
        k0 = ch[0].k_prev
        if not np.isfinite(truth_body_enu_m[k0]).all():
            continue
        T = gtsam.Pose3(gtsam.Rot3(R_enu_body[k0]), gtsam.Point3(*truth_body_enu_m[k0]))
        length = 0.0
        for r in ch:
            pi, pj = truth_body_enu_m[r.k_prev], truth_body_enu_m[r.k]
            if not np.isfinite(pj).all():
                break
            t_true = R_enu_body[r.k_prev].T @ (pj - pi)
            d_err.append(np.linalg.norm(np.asarray(r.T_prev_curr.translation()) - t_true))
            dists.append(np.linalg.norm(pj - pi))
            length += dists[-1]
            T = T.compose(r.T_prev_curr)
            end_err = np.asarray(T.translation()) - pj
        if length > 0:
            ends.append((end_err, length))
    if not d_err:
        return {"n_intervals": 0}
    d_err = np.array(d_err)
    longest = max(ends, key=lambda x: x[1])
    tot_l = sum(b for _, b in ends)
    return {"n_intervals": int(d_err.size), "distance_m": round(float(np.sum(dists)), 1),
            "rel_trans_err_median_m": round(float(np.median(d_err)), 4),
            "rel_trans_err_p95_m": round(float(np.percentile(d_err, 95)), 4),
            "n_chains": len(ends),
            "drift_pct_of_distance": round(100.0 * sum(float(np.linalg.norm(e)) for e, _ in ends) / tot_l, 3),
            "drift_h_pct_of_distance": round(100.0 * sum(float(np.hypot(e[0], e[1])) for e, _ in ends) / tot_l, 3),
            "longest_chain_m": round(float(longest[1]), 1),
            "longest_chain_drift_pct": round(100.0 * float(np.linalg.norm(longest[0])) / float(longest[1]), 3)}


__all__ = ["truth_body_enu", "MatchErrors", "match_errors", "match_summary", "odometry_errors"]
