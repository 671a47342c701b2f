"""``pgnss run``: the main job, as a small pipeline that reads like its data flow.

    data set -> snapshot (ls, wls, dgnss) -> GNSS events -> LiDAR pass
             -> navigators (fgo_fixed_lag, fusion_fixed_lag, ukf; causal) -> wls_nc
             -> batches (fgo_batch, fusion_batch; offline)
             -> city methods (fgo_city_fixed_lag, wls_city, fgo_city_batch; their oracles)
             -> run folder

A method that fails is reported, the others still run, and the run is marked incomplete (exit
code 1).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ..config import Method, RunConfig
from ..errors import PgnssError, SolverError
from ..evaluation.metrics import ErrorStats
from ..io.solution_files import atomic_write
from .dataset import Dataset, Progress, load_dataset
from .outputs import RunOutputs, check_run_folder, prepare_run_folder
from ..methods import CITY_METHODS
from .stages import FUSION, NEEDS_WLS, SNAPSHOT, Stages

log = logging.getLogger("pgnss_graph.run")


@dataclass
class RunResult:
    out_dir: Path
    stats: dict[str, ErrorStats]
    errors: dict[str, str]
    metrics: dict
    stages: Stages
    match_errors: dict = field(default_factory=dict)  # per method: city-model match errors vs truth

    @property
    def complete(self) -> bool:
        return not self.errors

    @property
    def trajectories(self):
        return self.stages.results

    @property
    def dataset(self) -> Dataset:
        return self.stages.data


class RunPipeline:
    """Run every configured method on one data set and write the run folder."""

    def __init__(self, cfg: RunConfig, out_dir: str | Path, progress: Progress | None = None) -> None:
        self.cfg = cfg
        self.out = Path(out_dir)
        self.progress = progress or (lambda stage, f: None)

    def run(self) -> RunResult:
        cfg = self.cfg
        check_run_folder(self.out)  # before any data is read or simulated
        self.progress("reading data", 0.0)
        data = load_dataset(cfg, self.progress)
        prepare_run_folder(self.out)  # bad data leave no run folder (nor clear a previous one)
        with atomic_write(self.out / "config.yaml") as f:
            f.write(yaml.safe_dump(cfg.resolved(), sort_keys=False))
        st = Stages(cfg, data, self.progress)
        want = set(cfg.methods)
        for m in SNAPSHOT:
            if m in want:
                self._try(st, [m.value], lambda m=m: {m.value: st.snapshot(m)})
        if want & set(NEEDS_WLS):
            self._try(st, [m.value for m in NEEDS_WLS if m in want], st.gnss)
        if Method.FGO_FIXED_LAG in want or Method.WLS_NC in want or Method.FGO_BATCH in want:
            if Method.FGO_FIXED_LAG in want:
                self._try(st, ["fgo_fixed_lag"], lambda: self._online(st, "fgo"))
            if Method.WLS_NC in want:
                self._try(st, ["wls_nc"], lambda: {"wls_nc": st.wls_nc()})
            if Method.FGO_BATCH in want:
                if st.perception_on_safe():
                    self._try(st, ["fgo_batch_raw"], lambda: {"fgo_batch_raw": st.raw_batch()})
                self._try(st, ["fgo_batch"], lambda: {"fgo_batch": st.batch("fgo")})
        fusion = [m for m in FUSION if m in want]
        if fusion:
            why = ""
            try:
                why = st.fusion_unavailable()
            except PgnssError as exc:
                why = str(exc)
            if why:
                for m in fusion:
                    st.errors[m.value] = why
            else:
                if Method.FUSION_FIXED_LAG in want or Method.FUSION_BATCH in want:
                    keep = Method.FUSION_FIXED_LAG in want
                    self._try(st, ["fusion_fixed_lag"], lambda: self._online(st, "fusion", keep=keep))
                if Method.UKF in want:
                    self._try(st, ["ukf"], lambda: self._ukf(st))
                if Method.FUSION_BATCH in want:
                    self._try(st, ["fusion_batch"], lambda: {"fusion_batch": st.batch("fusion")})
        city = [m for m in CITY_METHODS if m in want]
        if city:
            names = [m.value for m in city]
            # no model: an error against them; a model away from the drive: a warning, and they
            # equal the plain methods
            if self._try(st, names, st.city_model_overlaps) is not None:
                if Method.FGO_CITY_FIXED_LAG in want:
                    self._try(st, ["fgo_city_fixed_lag"], lambda: self._online(st, "city"))
                if Method.WLS_CITY in want:
                    self._try(st, ["wls_city"], lambda: {"wls_city": st.wls_city()})
                if Method.FGO_CITY_BATCH in want:
                    self._try(st, ["fgo_city_batch"], lambda: {"fgo_city_batch": st.batch("city")})
                if cfg.city.oracle and data.truth is not None:
                    self._try(st, [n + "_oracle" for n in names], st.city_oracle)
        self.progress("writing the run folder", 0.0)
        outputs = RunOutputs(st, self.out)
        stats, metrics = outputs.write()
        return RunResult(self.out, stats, st.errors, metrics, st, outputs.match_errors)

    @staticmethod
    def _online(st: Stages, kind: str, keep: bool = True) -> dict:
        nav = st.navigator(kind)
        if not keep:
            return {}
        return {nav.name: nav.trajectory(smoothed=True), nav.name + "_filter": nav.trajectory(smoothed=False)}

    @staticmethod
    def _ukf(st: Stages) -> dict:
        """The filter's trajectory and its offline unscented RTS smoothing (the smoother the
        graph's smoothers are paired with)."""
        nav = st.ukf()
        return {"ukf": nav.trajectory(), "ukf_smoothed": nav.trajectory(smoothed=True)}

    @staticmethod
    def _try(st: Stages, names: list[str], work):
        """Run a stage; its results join the run, its failure is recorded against ``names``
        (then None is returned, else what the stage returned)."""
        if any(n in st.errors for n in names):
            return None
        try:
            out = work()
        except (SolverError, PgnssError) as exc:
            for n in names:
                st.errors.setdefault(n, str(exc))
            log.error("%s: %s", ", ".join(names), exc)
            return None
        if isinstance(out, dict):
            st.results.update(out)
        return out


__all__ = ["RunPipeline", "RunResult"]
