"""Calibration of the city-model match covariance so that its NEES is consistent.

Eq. (14) of Shetty & Gao sums the information of hundreds of features as if they were
independent; they are not (they share one ICP solution and one imperfect map), so R_L is far too
small. The stated covariance of a match is therefore

    R = scale * R_L + diag(floor_h^2, floor_h^2, floor_v^2)     (map frame, m^2)

``scale`` keeps the feature model's shape (which direction the scene constrains); the floor is
the map's own error (footprints displaced by metres in OSM-grade maps), which no number of
features averages away. The three constants are fitted by maximum likelihood of the match
errors against ground truth, e_k ~ N(0, R_k):

    min  sum_k  log det R_k + e_k^T R_k^-1 e_k

after which the time-average NEES is checked against its chi-square band (3 degrees of freedom).
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import minimize

from ..evaluation.consistency import nees, nees_band


class MatchCovarianceModel(BaseModel):
    """R = scale R_L + diag(floor_h^2, floor_h^2, floor_v^2); defaults from ``pgnss calibrate``
    on ``configs/run_calibration_canyon*.yaml`` (cities drawn with other seeds than the built-in
    and the kept-aside ones)."""

    model_config = ConfigDict(extra="forbid")
    # `pgnss calibrate` (the two calibration canyons pooled, physics: current, 381 accepted
    # matches; NEES 303.7 -> 3.00, horizontal 2.00 of 2, vertical 1.04 of 1): horizontally the
    # map's own error dominates (0.74 m per axis, which no number of features averages away);
    # vertically the map's ground, 0.5 m off at each footprint's base, leaves 0.21 m; the feature
    # information is inflated 75x for the correlation of neighbouring features that eq. (14)
    # ignores (the ground's hundreds of features most: with its own vertical scale the fit gives
    # a horizontal 68x and the same NEES). On the flat wave-1 canyons the fit was 5.6 / 0.862 / 0.
    scale: float = Field(75.4, gt=0)
    floor_h_m: float = Field(0.745, ge=0)
    floor_v_m: float = Field(0.207, ge=0)
    # not fitted by `pgnss calibrate` (a prior on the map, added by the matcher where it knows the
    # walls: navigation.matching.FootprintOrientation): OSM-grade footprints are turned by about a
    # degree, which moves a wall by that angle times its distance from the footprint's centre
    # (the degenerate corridor's 473 m block, mapped 1.4 deg off: matches 3.8 m off at 0.86 m)
    rotation_sigma_deg: float = Field(1.0, ge=0, description="footprint orientation error of the map")

    def covariance(self, info_map: np.ndarray) -> np.ndarray:
        """(3, 3) stated covariance from the summed feature information (3, 3), map frame;
        also (N, 3, 3) -> (N, 3, 3)."""
        floor = np.diag([self.floor_h_m ** 2, self.floor_h_m ** 2, self.floor_v_m ** 2])
        return self.scale * _pseudo_inverse(np.asarray(info_map, float)) + floor


def _pseudo_inverse(info: np.ndarray) -> np.ndarray:
    """Inverse of symmetric information matrices (..., 3, 3); directions without information
    (eigenvalue <= 1e-12) get a huge variance (1e12) instead of an error."""
    w, v = np.linalg.eigh(info)
    return np.einsum("...ij,...j,...kj->...ik", v, 1.0 / np.maximum(w, 1e-12), v)


def _check(errors_m, infos_map) -> tuple[np.ndarray, np.ndarray]:
    e = np.asarray(errors_m, float)
    I = np.asarray(infos_map, float)
    if e.ndim != 2 or e.shape[1] != 3:
        raise ValueError(f"errors must be an (N, 3) array of map-frame metres, got shape {e.shape}")
    if I.shape != (len(e), 3, 3):
        raise ValueError(f"information matrices must be ({len(e)}, 3, 3), one per error, "
                         f"got shape {I.shape}")
    bad = ~(np.isfinite(e).all(axis=1) & np.isfinite(I).all(axis=(1, 2)))
    if bad.any():
        raise ValueError(f"{int(bad.sum())} of {len(e)} matches have non-finite errors or "
                         f"information (first at index {int(np.argmax(bad))})")
    return e, I


def fit(errors_m: np.ndarray, infos_map: np.ndarray, start: MatchCovarianceModel | None = None
        ) -> MatchCovarianceModel:
    """Maximum-likelihood constants from match errors (N, 3) and their feature information (N, 3, 3)."""
    e, I = _check(errors_m, infos_map)
    if len(e) < 10:
        raise ValueError(f"calibration needs at least 10 matches with ground truth, got {len(e)}")
    s0 = start or MatchCovarianceModel()
    inv = _pseudo_inverse(I)  # the information part does not depend on the constants

    def model(x):
        return MatchCovarianceModel(scale=float(np.exp(x[0])), floor_h_m=float(np.exp(x[1])),
                                    floor_v_m=float(np.exp(x[2])))

    def nll(x):
        P = np.exp(x[0]) * inv + np.diag(np.exp(2.0 * np.array([x[1], x[1], x[2]])))
        sign, logdet = np.linalg.slogdet(P)
        return float(np.sum(logdet) + np.sum(nees(e, P)))

    # The likelihood is flat in log(scale) wherever one term dominates, so a single local search
    # stays where it starts: start from the given model and from a decade grid of scales (with
    # floors from the errors' own spread), keep the best.
    h0 = max(float(np.sqrt(np.mean(e[:, :2] ** 2))), 1e-3)
    v0 = max(float(np.sqrt(np.mean(e[:, 2] ** 2))), 1e-3)
    starts = [np.log([s0.scale, max(s0.floor_h_m, 1e-3), max(s0.floor_v_m, 1e-3)])]
    starts += [np.log([10.0 ** d, 0.5 * h0, 0.5 * v0]) for d in range(-6, 7, 2)]
    best = None
    for x0 in starts:
        res = minimize(nll, x0, method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-3, "maxiter": 2000})
        if best is None or res.fun < best.fun:
            best = res
    return model(best.x)


def consistency(errors_m: np.ndarray, infos_map: np.ndarray, m: MatchCovarianceModel) -> dict:
    """Time-average NEES, its 95 % band for 3 degrees of freedom, and whether it lies inside."""
    if len(errors_m) == 0:
        return {"n": 0, "nees_mean": None, "band": None, "consistent": None}
    e, I = _check(errors_m, infos_map)
    P = m.covariance(I)
    v = nees(e, P)
    lo, hi = nees_band(len(v), 3)
    mean = float(np.mean(v))
    return {"n": int(len(v)), "nees_mean": round(mean, 3), "band": [round(lo, 3), round(hi, 3)],
            "consistent": bool(lo <= mean <= hi), "nees": v}


__all__ = ["MatchCovarianceModel", "fit", "consistency"]
