"""Is this interval's LiDAR odometry consistent with the GNSS? The test both navigators apply.

An odometry interval is tested against the epoch's GNSS alone: a snapshot position from the
epoch's measurements as the navigator uses them (after its NLOS decisions; the same factors,
robust kernels included, solved on their own with the attitude held), its covariance inflated by
the misfit of its residuals (``navigator.residual_scale``). Two predictions of the epoch's
position are compared with it, horizontally (East, North: jumps and degenerate registrations
show there; the height is the GNSS's weakest direction): the odometry's (last estimate composed
with the interval's relative pose) and the motion model's (constant velocity, or the UKF's IMU
prediction), each with its own covariance. The odometry is rejected when its normalised
innovation squared exceeds the chi-square quantile of ``probability`` (2 degrees of freedom)
*and* ``dominance`` times the motion model's: the GNSS and the motion model then agree against
the odometry (a jump, a registration that did not move). When the GNSS misfits both
predictions, the GNSS is the suspect, not the odometry. A single-epoch fix in a deep canyon is
often too weak to see a few metres (7-17 m sigma along the street on the short drive), so a
second test compares the odometry with the motion model directly: a departure beyond the
``motion_probability`` quantile of what the motion model allows (its acceleration noise, the
odometry's own covariance) is rejected unless the GNSS favours the odometry. A rejected
interval is bridged by the
motion model (the navigator's linearisation point becomes its prediction) and its reason joins
the report. The test is causal: the epoch's own measurements and the past only.

With fewer than ``min_measurements`` GNSS measurements the epoch has nothing to arbitrate with;
the odometry is then used untested and its registration covariance (``lidar.degeneracy``) is the
only protection. A registration's degeneracy is reported either way.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.stats import chi2

USED, REJECTED, UNTESTED, DISABLED = "used", "rejected", "untested", "disabled"


class OdometryGateSettings(BaseModel):
    """The consistency test of LiDAR odometry against the GNSS (``fusion.odometry_gate``)."""

    model_config = ConfigDict(extra="forbid")

    enabled: bool = True
    probability: float = Field(0.999, gt=0.5, lt=1.0)
    min_measurements: int = Field(5, ge=1, description="GNSS measurements an epoch needs to test the odometry")
    dominance: float = Field(4.0, ge=1.0, description="the odometry's NIS over the motion model's needed to reject")
    motion_probability: float = Field(0.9999, gt=0.5, lt=1.0, description="odometry against the motion model alone")


@dataclass
class OdometryVerdict:
    """The gate's decision on one interval.

    Attributes
    ----------
    k : epoch number the interval ends at;  status : 'used', 'rejected', 'untested', 'disabled'
    nis : normalised innovation squared (NaN when not tested);  threshold : its chi-square bound
    degeneracy : the interval's worst registration eigenvalue ratio (0 degenerate, 1 isotropic)
    innovation_m : (2,) GNSS fix less the odometry's prediction, East and North (NaN when not tested)
    reason : one line for the report
    degenerate : a registration of the interval left a direction free (``lidar.degeneracy``)
    """

    k: int
    status: str
    nis: float
    threshold: float
    degeneracy: float
    innovation_m: np.ndarray
    reason: str
    degenerate: bool = False

    @property
    def accepted(self) -> bool:
        return self.status != REJECTED


def gnss_fix(builder, ep, pose_guess: gtsam.Pose3, clocks_s: dict[str, float]):
    """The epoch's GNSS alone: (p (3,), cov (3, 3)) of the body origin in ENU, or None.

    ``builder`` (``GnssGraphBuilder``) makes the same factors the navigator uses for ``ep``, on a
    state of their own; the attitude is held at ``pose_guess`` (the epoch's GNSS does not see it)
    and the covariance is scaled by the residuals' robust scale where they misfit their model.
    """
    from ..estimators.gnss_graph import StateGuess
    from ..factors import keys as K
    from .navigator import residual_scale

    guess = StateGuess(pose_guess, np.zeros(3), dict(clocks_s), 0.0)
    g = builder.measurement_factors(ep, 0, guess, None)
    if g.size() < 4:
        return None
    g.add(gtsam.PriorFactorPose3(K.X(0), pose_guess, gtsam.noiseModel.Diagonal.Sigmas(
        np.array([1e-3, 1e-3, 1e-3, 1e4, 1e4, 1e4]))))
    g.push_back(builder.weak_clock_priors(0, guess))
    v = gtsam.Values()
    v.insert(K.X(0), pose_guess)
    for sy in builder.systems:
        v.insert(K.C(sy, 0), float(clocks_s.get(sy, 0.0)))
    sd_vals, _ = builder.sd_clock_values(ep, 0, guess)
    v.insert(sd_vals)
    try:
        res = gtsam.LevenbergMarquardtOptimizer(g, v).optimize()
        c6 = gtsam.Marginals(g, res).marginalCovariance(K.X(0))
    except RuntimeError:
        return None
    pose = res.atPose3(K.X(0))
    R = pose.rotation().matrix()
    cov = R @ c6[3:, 3:] @ R.T
    ant = builder.antenna_ecef(StateGuess(pose, np.zeros(3), {}, 0.0))
    scale = max(1.0, residual_scale(ep, ant, builder.use_sd))
    p = np.asarray(pose.translation())
    if not (np.isfinite(p).all() and np.isfinite(cov).all()):
        return None
    return p, cov * scale ** 2


def _nis(nu: np.ndarray, S: np.ndarray) -> float:
    try:
        return float(np.asarray(nu, float) @ np.linalg.solve(S, np.asarray(nu, float)))
    except np.linalg.LinAlgError:
        return float("inf")


class OdometryGate:
    """Applies :class:`OdometryGateSettings` and keeps every verdict (``verdicts``)."""

    def __init__(self, settings: OdometryGateSettings | None = None, degenerate_below: float = 0.05) -> None:
        self.s = settings or OdometryGateSettings()
        self.threshold = float(chi2.ppf(self.s.probability, 2))
        self.motion_threshold = float(chi2.ppf(self.s.motion_probability, 2))
        self.degenerate_below = degenerate_below
        self.verdicts: list[OdometryVerdict] = []

    def test(self, k: int, degeneracy: float, n_measurements: int, fix=None, odometry=None,
             motion=None, relative=None, free_frames: int | None = None) -> OdometryVerdict:
        """Decide on the interval ending at epoch ``k``.

        ``fix``: (p (3,), cov (3, 3)) the epoch's GNSS position (ENU, body origin), None when it
        could not be solved; ``odometry`` / ``motion``: (p, cov) the two predictions of the same
        point (None: no motion model to compare with, the odometry is judged alone);
        ``relative``: cov (3, 3) of odometry minus motion prediction (their shared previous
        state cancels), for the direct comparison (None: not made); ``free_frames``: the
        interval's registrations that left a direction free (None: judged by ``degeneracy``).
        """
        nan2 = np.full(2, np.nan)
        degenerate = degeneracy < self.degenerate_below if free_frames is None else free_frames > 0
        deg = ""
        if degenerate:
            free = f"{free_frames} registration(s) with a free direction, " if free_frames else ""
            deg = f"; degenerate ({free}eigenvalue ratio {degeneracy:.3f})"
        if not self.s.enabled:
            v = OdometryVerdict(k, DISABLED, np.nan, self.threshold, degeneracy, nan2, "gate disabled" + deg)
        elif n_measurements < self.s.min_measurements or fix is None or odometry is None:
            v = OdometryVerdict(k, UNTESTED, np.nan, self.threshold, degeneracy, nan2,
                                f"{n_measurements} GNSS measurements: nothing to test against" + deg)
        else:
            nu = np.asarray(fix[0], float)[:2] - np.asarray(odometry[0], float)[:2]
            nis = _nis(nu, np.asarray(fix[1], float)[:2, :2] + np.asarray(odometry[1], float)[:2, :2])
            nis_m = (_nis(np.asarray(fix[0], float)[:2] - np.asarray(motion[0], float)[:2],
                          np.asarray(fix[1], float)[:2, :2] + np.asarray(motion[1], float)[:2, :2])
                     if motion is not None else 0.0)
            d2 = (_nis(np.asarray(odometry[0], float)[:2] - np.asarray(motion[0], float)[:2],
                       np.asarray(relative, float)[:2, :2])
                  if motion is not None and relative is not None else 0.0)
            if not np.isfinite(nis):
                v = OdometryVerdict(k, UNTESTED, np.nan, self.threshold, degeneracy, nu,
                                    "singular innovation covariance" + deg)
            elif d2 > self.motion_threshold and nis >= nis_m:
                v = OdometryVerdict(k, REJECTED, nis, self.threshold, degeneracy, nu,
                                    f"departs from the motion model by {d2:.1f} > {self.motion_threshold:.1f} "
                                    f"(NIS) and the GNSS does not favour it (NIS {nis:.1f} vs {nis_m:.1f})" + deg)
            elif nis > self.threshold and nis > self.s.dominance * nis_m:
                v = OdometryVerdict(k, REJECTED, nis, self.threshold, degeneracy, nu,
                                    f"inconsistent with the GNSS: NIS {nis:.1f} > {self.threshold:.1f} "
                                    f"(motion model {nis_m:.1f}), innovation {np.linalg.norm(nu):.2f} m" + deg)
            elif nis > self.threshold:
                v = OdometryVerdict(k, USED, nis, self.threshold, degeneracy, nu,
                                    f"NIS {nis:.1f} > {self.threshold:.1f} but the motion model misfits the "
                                    f"GNSS as much ({nis_m:.1f}): the GNSS is the suspect" + deg)
            else:
                v = OdometryVerdict(k, USED, nis, self.threshold, degeneracy, nu, "consistent" + deg)
        v.degenerate = bool(degenerate)
        self.verdicts.append(v)
        return v

    def reject(self, k: int, degeneracy: float, nis: float, threshold: float, reason: str,
               free_frames: int = 0) -> OdometryVerdict:
        """Record an interval another test rejected (the UKF's NIS against its own prediction)."""
        v = OdometryVerdict(k, REJECTED, nis, threshold, degeneracy, np.full(2, np.nan), reason, free_frames > 0)
        self.verdicts.append(v)
        return v

    def summary(self) -> dict:
        """Counts and the rejected intervals, for ``metrics.json`` and the report."""
        st = [v.status for v in self.verdicts]
        nis = np.array([v.nis for v in self.verdicts], float)
        return {
            "intervals": len(st), "used": st.count(USED), "rejected": st.count(REJECTED),
            "untested": st.count(UNTESTED), "disabled": st.count(DISABLED),
            "degenerate": int(sum(v.degenerate for v in self.verdicts)),
            "threshold_nis": self.threshold,
            "nis_median": float(np.nanmedian(nis)) if np.isfinite(nis).any() else None,
            "rejections": [{"k": v.k, "nis": v.nis, "reason": v.reason} for v in self.verdicts
                           if v.status == REJECTED][:50],
        }


__all__ = ["OdometryGateSettings", "OdometryVerdict", "OdometryGate", "gnss_fix",
           "USED", "REJECTED", "UNTESTED", "DISABLED"]
