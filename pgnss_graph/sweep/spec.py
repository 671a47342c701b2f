"""The sweep file (``pgnss sweep SWEEP.yaml``) and the cells it expands to.

A sweep names run configurations (``scenarios``), ``seeds``, configuration ``overrides`` and
``methods``; their product is the set of *cells*, one ``pgnss run`` of one method each::

    name: seeds
    scenarios: [run_short_test.yaml]     # run configurations (a path, or a built-in name)
    seeds: [1, 2, 3, 4, 5, 6, 7, 8]      # scenario.seed of each data set (none: the file's own)
    methods: [wls, fgo_batch]
    fixed:                               # one value, applied to every cell
      scenario.vehicle.duration_s: 20
    overrides:                           # lists of alternatives: their product is swept
      graph.lag_s: [5, 10, 20]
    pairings:                            # paired comparisons, a - b per seed
      - [fgo_batch, wls]

A dot path starting ``scenario.`` sets a field of the simulated data set's scenario file (the
one ``dataset.scenario`` names); any other sets a field of the run configuration. The seed list
is a shorthand for ``scenario.seed``. Each (scenario, seed, scenario fields) is one data set,
simulated once and shared by every cell on it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .. import __version__
from ..config import DatasetKind, RunConfig, load_run_config
from ..errors import ConfigError
from ..evaluation.sweep_stats import parse_side
from ..methods import Method, trajectories_of
from ..sim.scenario import Scenario, builtin_or_path, format_validation_error, load_yaml_model, scenario_to_yaml

#: the prefix of a dot path that sets a scenario field instead of a run-configuration one
SCENARIO_PREFIX = "scenario."


class SweepSpec(BaseModel):
    """A sweep file (unknown keys are errors, as in every configuration file).

    Attributes
    ----------
    name : the sweep's name (default: the file's stem)
    scenarios : run configurations; relative paths from the sweep file's folder, or built-in names
    seeds : ``scenario.seed`` of the data sets (None: each scenario file's own seed)
    methods : the methods, one cell each
    fixed : dot path -> value, applied to every cell
    overrides : dot path -> list of values; every combination is one *variant*
    pairings : (a, b) trajectory names compared seed by seed as ``a - b`` within each variant, or
        across two: ``'fgo_fixed_lag [graph.lag_s=5]'`` names a variant's trajectory
    plots : per-cell run plots (off by default: they cost seconds a cell and the sweep's summary
        has its own figure)
    level : confidence level of the intervals (0.95: 95 %)
    pool_scenarios : the scenarios are samples of one population (a scenario family, each city
        one sample): besides each scenario's own means over its seeds, the report gives means and
        paired comparisons over every (scenario, seed) data set
        (:func:`pgnss_graph.evaluation.sweep_stats.pool_scenarios`)
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: Optional[str] = None
    scenarios: list[Path] = Field(min_length=1)
    seeds: Optional[list[int]] = Field(None, min_length=1)
    methods: list[Method] = Field(min_length=1)
    fixed: dict[str, Any] = Field(default_factory=dict)
    overrides: dict[str, list[Any]] = Field(default_factory=dict)
    pairings: list[tuple[str, str]] = Field(default_factory=list)
    plots: bool = False
    level: float = Field(0.95, gt=0, lt=1)
    pool_scenarios: bool = False

    @field_validator("seeds")
    @classmethod
    def _unique_seeds(cls, v):
        if v is not None and len(set(v)) != len(v):
            raise ValueError("seeds repeat: each seed is one data set")
        return v

    @field_validator("methods")
    @classmethod
    def _unique_methods(cls, v):
        if len(set(v)) != len(v):
            raise ValueError("methods repeat")
        return v

    @field_validator("overrides")
    @classmethod
    def _alternatives(cls, v):
        for k, vals in v.items():
            if not vals:
                raise ValueError(f"{k}: an empty list of values sweeps nothing")
        return v

    @field_validator("fixed", "overrides")
    @classmethod
    def _paths(cls, v):
        for k in v:
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", k):
                raise ValueError(f"{k!r} is not a dot path (section.key)")
            if k == "methods":
                raise ValueError("methods is the sweep's own list, not an override")
        return v


@dataclass(frozen=True, eq=False)  # compared by identity: a run configuration is not hashable
class Cell:
    """One run of one method on one data set.

    Attributes
    ----------
    scenario : the run configuration's name (its file stem)
    seed : the data set's scenario seed
    variant : the override combination, as ``path=value`` pairs ('default': none)
    method : the method run
    config : the cell's run configuration (``dataset.scenario``: ``scenario_file``)
    scenario_file : the derived scenario file (None for a RINEX data set), written by the runner
    scenario_yaml : its text
    key : a hash of everything that decides the cell's result (a marker with another key is stale)
    """

    scenario: str
    seed: int | None
    variant: str
    method: str
    config: RunConfig
    scenario_file: Path | None
    scenario_yaml: str | None
    key: str

    @property
    def folder(self) -> Path:
        """The cell's run folder, relative to the sweep folder."""
        seed = "seed-own" if self.seed is None else f"seed{self.seed}"
        return Path("cells") / _slug(self.scenario) / _slug(self.variant) / seed / self.method

    @property
    def label(self) -> str:
        return f"{self.scenario} seed {self.seed} [{self.variant}] {self.method}"


def load_sweep(path: str | Path) -> tuple[SweepSpec, Path]:
    """Read a sweep file (a path, or a built-in name such as ``sweep_seeds``).

    Returns the spec, with ``scenarios`` resolved (relative to the file's folder, else built-in),
    and the file's path.

    Raises
    ------
    ConfigError
        missing file, invalid YAML, unknown key, invalid value, a scenario that does not load.
    """
    p = builtin_or_path(path)
    spec = load_yaml_model(p, SweepSpec, "sweep file")
    base = p.resolve().parent
    resolved = []
    for s in spec.scenarios:
        q = s if s.is_absolute() else base / s
        if not q.exists():
            q = builtin_or_path(s.name) if s.parent == Path(".") else q
        if not q.exists():
            raise ConfigError(f"{p}: scenarios: run configuration not found: {s}")
        resolved.append(q.resolve())
    spec.scenarios = resolved
    if spec.name is None:
        spec.name = p.stem
    return spec, p


def _set_path(data: dict, dotted: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``'a.b.c'``, creating missing sections."""
    keys = dotted.split(".")
    cur = data
    for i, k in enumerate(keys[:-1]):
        nxt = cur.get(k)
        if nxt is None:
            nxt = cur[k] = {}
        elif not isinstance(nxt, dict):
            raise ConfigError(f"{'.'.join(keys[:i + 1])} is a value, not a section")
        cur = nxt
    cur[keys[-1]] = value


def _label(combo: dict[str, Any]) -> str:
    if not combo:
        return "default"
    return " ".join(f"{k}={json.dumps(v, separators=(',', ':')) if not isinstance(v, str) else v}"
                    for k, v in combo.items())


def _slug(text: str) -> str:
    """A folder name for ``text`` (long ones keep a readable head and a hash)."""
    s = re.sub(r"[^A-Za-z0-9._=-]+", "_", text).strip("_") or "_"
    if len(s) > 80:
        s = s[:60] + "-" + hashlib.sha256(text.encode()).hexdigest()[:12]
    return s


def _edited(model, data: dict, edits: dict[str, Any], key_prefix: str, validation_prefix: str):
    """``model`` validated from ``data`` with the dot-path ``edits`` applied; a bad path or value
    is a ConfigError prefixed with ``key_prefix`` + the path, or ``validation_prefix``."""
    for k, v in edits.items():
        try:
            _set_path(data, k, v)
        except ConfigError as exc:
            raise ConfigError(f"{key_prefix}{k}: {exc}") from None
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(validation_prefix + format_validation_error(exc)) from None


def _scenario_for(cfg: RunConfig, edits: dict[str, Any], where: str) -> tuple[Scenario, str]:
    """The run's scenario with ``edits`` (dot paths below ``scenario.``) applied to the file's own
    keys, so a ``physics`` preset still fills in only what the file and the edits leave out."""
    path = cfg.dataset.scenario
    raw = yaml.safe_load(path.read_text()) or {}
    sc = _edited(Scenario, raw, edits, f"{where}: scenario.", f"{where}: scenario {path.name}: ")
    if sc.city.footprints_file is not None and not sc.city.footprints_file.is_absolute():
        sc.city.footprints_file = (path.parent / sc.city.footprints_file).resolve()
    return sc, scenario_to_yaml(sc)


def expand_cells(spec: SweepSpec, out_dir: str | Path, where: str = "sweep") -> list[Cell]:
    """Every cell of the sweep, in a stable order (scenario, variant, seed, method).

    Nothing is written: each cell's ``scenario_file`` lies in ``out_dir/scenarios``, named by its
    content, and the runner writes it. Every cell's configuration is validated here, so a bad
    value fails the sweep before anything runs. ``where`` names the sweep file in errors.
    """
    out_dir = Path(out_dir).absolute()
    grid_keys = list(spec.overrides)
    combos = [dict(zip(grid_keys, vals)) for vals in itertools.product(*(spec.overrides[k] for k in grid_keys))]
    cells: list[Cell] = []
    for run_path in spec.scenarios:
        base = load_run_config(run_path)
        stem = run_path.stem
        for combo in combos:
            edits = {**spec.fixed, **combo}
            sc_edits = {k[len(SCENARIO_PREFIX):]: v for k, v in edits.items() if k.startswith(SCENARIO_PREFIX)}
            run_edits = {k: v for k, v in edits.items() if not k.startswith(SCENARIO_PREFIX)}
            data = base.model_dump(mode="json")
            data["plots"] = spec.plots
            cfg0 = _edited(RunConfig, data, run_edits, f"{where}: ", f"{where}: {_label(run_edits)}: ")
            simulated = cfg0.dataset.kind == DatasetKind.SIMULATED
            if not simulated and (sc_edits or spec.seeds):
                raise ConfigError(f"{where}: {run_path.name} reads RINEX files: seeds and scenario.* "
                                  "overrides need a simulated data set")
            for seed in (spec.seeds or [None]):
                sc_file, sc_text, seed_used = None, None, seed
                if simulated:
                    e = dict(sc_edits)
                    if seed is not None:
                        e["seed"] = seed
                    sc, sc_text = _scenario_for(cfg0, e, where)
                    seed_used = sc.seed
                    h = hashlib.sha256(sc_text.encode()).hexdigest()[:12]
                    sc_file = out_dir / "scenarios" / f"{sc.name}-seed{sc.seed}-{h}.yaml"
                for m in spec.methods:
                    cfg = cfg0.model_copy(deep=True)
                    cfg.methods = [m]
                    cfg.name = f"{stem}-seed{seed_used}" if seed_used is not None else stem
                    if sc_file is not None:
                        cfg.dataset.scenario = sc_file
                    resolved = cfg.resolved()
                    if sc_file is not None:  # the scenario by its content: a moved sweep folder stays finished
                        resolved["dataset"]["scenario"] = None
                    key_src = json.dumps(resolved, sort_keys=True) + (sc_text or "") + __version__
                    key = hashlib.sha256(key_src.encode()).hexdigest()[:16]
                    cells.append(Cell(stem, seed_used, _label(combo), m.value, cfg, sc_file, sc_text, key))
    variants = {c.variant for c in cells}
    written = sorted({t for m in spec.methods for t in trajectories_of(m)})
    for pair in spec.pairings:
        for side in pair:
            name, var = parse_side(side)
            if name not in written:
                raise ConfigError(f"{where}: pairings: {side!r}: no method of the sweep writes a trajectory "
                                  f"{name!r} (they write: {', '.join(written)})")
            if var is not None and var not in variants:
                raise ConfigError(f"{where}: pairings: {side!r}: no variant {var!r} (the sweep's: "
                                  f"{', '.join(sorted(variants))})")
    folders = [c.folder for c in cells]
    if len(set(folders)) != len(folders):
        raise ConfigError(f"{where}: two cells share a folder (scenarios with the same file name, or "
                          "override values that differ only in punctuation): rename one")
    return cells


__all__ = ["SweepSpec", "Cell", "load_sweep", "expand_cells", "SCENARIO_PREFIX"]
