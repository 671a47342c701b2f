"""``pgnss calibrate``: fit the city-model match covariance on a data set with ground truth.

    run config -> fusion run (the same pipeline as ``pgnss run``) -> accepted matches of
    ``fusion_batch`` -> errors against the truth + raw feature information
    -> maximum-likelihood constants (``citymodel.calibration.fit``) -> NEES before / after
    -> a YAML fragment ``fusion: {covariance: {...}}`` to put in run configs

Fit on one data set, evaluate on others: the built-in defaults come from the calibration
canyon (``configs/run_calibration_canyon.yaml``, a city drawn with another seed), never from the
scenario the acceptance figures are measured on.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from .citymodel.calibration import MatchCovarianceModel, consistency, fit
from .config import Method, RunConfig
from .errors import PgnssError
from .pipeline import Progress, RunPipeline


@dataclass
class CalibrationResult:
    """Fitted constants, the consistency before and after, and the run folder used."""

    before: MatchCovarianceModel
    after: MatchCovarianceModel
    n_matches: int
    consistency_before: dict
    consistency_after: dict
    run_dir: Path

    def as_yaml(self, source: str) -> str:
        cb, ca = self.consistency_before, self.consistency_after
        head = (f"# pgnss calibrate {source}: {self.n_matches} accepted city-model matches.\n"
                f"# NEES time-average (3 dof) before {cb['nees_mean']} -> after {ca['nees_mean']}, "
                f"95 % band {ca['band']}.\n# Put this block in a run configuration.\n")
        body = {"fusion": {"covariance": {k: float(f"{v:.4g}") for k, v in self.after.model_dump().items()}}}
        return head + yaml.safe_dump(body, sort_keys=False)


def calibrate(cfg: RunConfig, out_dir: str | Path, progress: Progress | None = None,
              method: Method = Method.FUSION_BATCH) -> CalibrationResult:
    """Run the fusion of ``cfg`` and fit the match covariance to its accepted matches.

    Raises
    ------
    PgnssError
        the data set has no ground truth, the fusion failed, or too few matches were accepted.
    """
    from scipy.spatial.transform import Rotation

    from .evaluation.fusion_metrics import match_errors, truth_body_enu

    methods = list(dict.fromkeys([Method.WLS, Method.FUSION_FIXED_LAG, method]))
    cfg = cfg.model_copy(update={"methods": methods})
    pipe = RunPipeline(cfg, out_dir, progress)
    res = pipe.run()
    data_truth = pipe.data.truth if getattr(pipe, "data", None) is not None else None
    if data_truth is None:
        raise PgnssError(f"{cfg.run_name}: calibration needs ground truth (dataset.truth)")
    if method.value not in res.metrics["methods"] or not pipe.fusion:
        raise PgnssError(f"{cfg.run_name}: {method.value} failed: {res.errors.get(method.value, 'no result')}")
    r = pipe.results[method.value]
    frame = pipe.frame
    R = Rotation.from_quat(r.quat_xyzw).as_matrix()
    truth = truth_body_enu(data_truth, r.t_s, frame, R, pipe.data.lever_arm_m)
    me = match_errors(pipe.fusion["priors"][method.value], r.t_s, truth)
    u = me.usable
    if u.sum() < 20:
        raise PgnssError(f"{cfg.run_name}: only {int(u.sum())} accepted matches with truth; need >= 20")
    # the fitted data, for plots and other models (errors ENU m, raw information, epoch times)
    np.savez(Path(out_dir) / "calibration_matches.npz", err_enu_m=me.err_enu_m[u], info_map=me.info_map[u],
             t_s=me.t_s[u], k=me.k[u])
    before = cfg.fusion.covariance
    after = fit(me.err_enu_m[u], me.info_map[u], before)
    cb = consistency(me.err_enu_m[u], me.info_map[u], before)
    ca = consistency(me.err_enu_m[u], me.info_map[u], after)
    cb.pop("nees")
    ca.pop("nees")
    return CalibrationResult(before, after, int(u.sum()), cb, ca, Path(out_dir))


__all__ = ["calibrate", "CalibrationResult"]
