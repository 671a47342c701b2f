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
    on ``configs/calibration_canyon.yaml`` (a city drawn with another seed than the built-in one)."""

    model_config = ConfigDict(extra="forbid")
    scale: float = Field(100.0, gt=0)
    floor_h_m: float = Field(0.8, ge=0)
    floor_v_m: float = Field(0.3, ge=0)

    def covariance(self, info_map: np.ndarray) -> np.ndarray:
        """(3, 3) stated covariance from the summed feature information (3, 3), map frame."""
        floor = np.diag([self.floor_h_m ** 2, self.floor_h_m ** 2, self.floor_v_m ** 2])
        w, v = np.linalg.eigh(np.asarray(info_map, float))
        inv = (v / np.maximum(w, 1e-12)) @ v.T  # directions without information: huge variance
        return self.scale * inv + floor


def fit(errors_m: np.ndarray, infos_map: np.ndarray, start: MatchCovarianceModel | None = None
        ) -> MatchCovarianceModel:
    """Maximum-likelihood constants from match errors (N, 3) and their feature information (N, 3, 3)."""
    e = np.asarray(errors_m, float)
    I = np.asarray(infos_map, float)
    if len(e) < 10:
        raise ValueError(f"calibration needs at least 10 matches with ground truth, got {len(e)}")
    s0 = start or MatchCovarianceModel()

    def model(x):
        return MatchCovarianceModel(scale=float(np.exp(x[0])), floor_h_m=float(np.exp(x[1])),
                                    floor_v_m=float(np.exp(x[2])))

    def nll(x):
        m = model(x)
        P = np.array([m.covariance(i) for i in I])
        sign, logdet = np.linalg.slogdet(P)
        return float(np.sum(logdet) + np.sum(nees(e, P)))

    x0 = np.log([s0.scale, max(s0.floor_h_m, 1e-3), max(s0.floor_v_m, 1e-3)])
    res = minimize(nll, x0, method="Nelder-Mead", options={"xatol": 1e-3, "fatol": 1e-3, "maxiter": 2000})
    return model(res.x)


def consistency(errors_m: np.ndarray, infos_map: np.ndarray, m: MatchCovarianceModel) -> dict:
    """Time-average NEES, its 95 % band for 3 degrees of freedom, and whether it lies inside."""
    e = np.asarray(errors_m, float)
    if len(e) == 0:
        return {"n": 0, "nees_mean": None, "band": None, "consistent": None}
    P = np.array([m.covariance(i) for i in infos_map])
    v = nees(e, P)
    lo, hi = nees_band(len(v), 3)
    mean = float(np.mean(v))
    return {"n": int(len(v)), "nees_mean": round(mean, 3), "band": [round(lo, 3), round(hi, 3)],
            "consistent": bool(lo <= mean <= hi), "nees": v}


__all__ = ["MatchCovarianceModel", "fit", "consistency"]
