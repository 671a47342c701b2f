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
from .pipeline import RunPipeline
from .pipeline.dataset import Progress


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


def collect_matches(cfg: RunConfig, out_dir: str | Path, progress: Progress | None = None,
                    method: Method = Method.FUSION_BATCH) -> dict[str, np.ndarray]:
    """Run the fusion of ``cfg`` and return its accepted matches with truth: ``err_enu_m``
    (m, 3) matched minus true body position, ``info_map`` (m, 3, 3) raw feature information,
    ``t_s`` (m,) GPS seconds; also saved as ``calibration_matches.npz`` in the run folder.

    Raises
    ------
    PgnssError
        the data set has no ground truth, or the fusion failed.
    """
    methods = list(dict.fromkeys([Method.WLS, Method.FUSION_FIXED_LAG, method]))
    cfg = cfg.model_copy(update={"methods": methods})
    res = RunPipeline(cfg, out_dir, progress).run()
    if res.dataset.truth is None:
        raise PgnssError(f"{cfg.run_name}: calibration needs ground truth (dataset.truth)")
    # the run's own match errors against the truth (pipeline.outputs)
    me = res.match_errors.get(method.value)
    if method.value not in res.trajectories or me is None:
        raise PgnssError(f"{cfg.run_name}: {method.value} failed: {res.errors.get(method.value, 'no result')}")
    u = me.usable
    out = {"err_enu_m": me.err_enu_m[u], "info_map": me.info_map[u], "t_s": me.t_s[u], "k": me.k[u]}
    np.savez(Path(out_dir) / "calibration_matches.npz", **out)
    return out


def calibrate(cfgs: list[RunConfig], out_dir: str | Path, progress: Progress | None = None,
              method: Method = Method.FUSION_BATCH) -> CalibrationResult:
    """Fit the match covariance to the accepted matches of one or more data sets (pooled).

    Every data set runs in its own sub-folder of ``out_dir``. Pooling several cities matters:
    the horizontal floor is the map's error, which differs from one map to the next.

    Raises
    ------
    PgnssError
        a data set without truth or whose fusion failed, or fewer than 20 matches in all.
    """
    errs, infos = [], []
    for cfg in cfgs:
        m = collect_matches(cfg, Path(out_dir) / cfg.run_name, progress, method)
        errs.append(m["err_enu_m"])
        infos.append(m["info_map"])
    e = np.concatenate(errs) if errs else np.zeros((0, 3))
    info = np.concatenate(infos) if infos else np.zeros((0, 3, 3))
    if len(e) < 20:
        raise PgnssError(f"only {len(e)} accepted matches with truth in {', '.join(c.run_name for c in cfgs)}; "
                         "need >= 20")
    before = cfgs[0].fusion.covariance
    after = fit(e, info, before)
    cb = consistency(e, info, before)
    ca = consistency(e, info, after)
    cb.pop("nees")
    ca.pop("nees")
    return CalibrationResult(before, after, int(len(e)), cb, ca, Path(out_dir))


__all__ = ["calibrate", "collect_matches", "CalibrationResult"]
