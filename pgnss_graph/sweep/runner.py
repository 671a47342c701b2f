"""Running a sweep's cells on Dask distributed, resumably.

Task graph: one *data-set task* per distinct simulated data set (the simulation, cached on disk
in ``~/.cache/pgnss_graph``, and the LiDAR pass its cells share), and one *cell task* per cell,
depending on its data set's task. Two workers therefore never simulate the same data set at
once (the simulator's cache is not safe against that: the second would find the folder the
first is filling). Cells run as they can and land in the sweep folder as they finish::

    SWEEP/sweep.json                       the resolved sweep (what the cells were expanded from)
    SWEEP/scenarios/*.yaml                 each data set's scenario (seed and overrides applied)
    SWEEP/cells/<scenario>/<variant>/seed<k>/<method>/   a run folder (``pgnss run``) + cell.json
    SWEEP/cells.csv                        one row per (cell, trajectory), rewritten as cells finish
    SWEEP/summary.md, summary.json, means.png

A cell is finished when its folder holds ``cell.json`` with the cell's key: written atomically
and last, after the run folder is complete, so a crash, a lost worker or Ctrl-C leaves no cell
that looks finished; a rerun into the same folder skips every finished cell and recomputes
nothing of it. A cell that fails (its error in the table, a traceback in ``error.txt``) is tried
again on a rerun; the other cells go on.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import shutil
import time
import traceback
import uuid
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from .. import __version__
from ..errors import ConfigError, OutputError, PgnssError
from ..evaluation.sweep_stats import pool_scenarios, summarise
from ..io.solution_files import atomic_write, check_writable_folder, read_epoch_errors, write_json
from .spec import Cell, SweepSpec, expand_cells

log = logging.getLogger("pgnss_graph.sweep")

#: the complete marker of a cell folder (written last, atomically)
MARKER = "cell.json"
#: the columns of ``cells.csv`` (metrics: ``h_*`` in metres, availability a share 0..1, times in s:
#: ``runtime_s`` the method's own, ``cell_s`` the cell's wall time, ``cell_cpu_s`` its CPU time,
#: below ``cell_s`` when the worker shared its core)
COLUMNS = ("scenario", "seed", "variant", "method", "trajectory", "status", "h_mean_m", "h_p95_m", "h_rms_m",
           "availability", "n_epochs", "runtime_s", "cell_s", "cell_cpu_s", "folder", "error")
#: methods that use the LiDAR pass: always (the fusion), or through the perception's NLOS walls
_FUSION = {"fusion_batch", "fusion_fixed_lag", "ukf"}
_PERCEPTION = {"fgo_batch", "fgo_fixed_lag", "wls_nc"}


def _uses_lidar_pass(cell: Cell) -> bool:
    """Whether the cell's method reads the LiDAR pass (the data-set task then records it once)."""
    return cell.method in _FUSION or (cell.method in _PERCEPTION and cell.config.perception.enabled is not False)

Progress = Callable[[str, float], None]
CellRunner = Callable[[Cell, Path], list[dict]]


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out_dir : the sweep folder;  rows : the cell table (``COLUMNS``)
    n_cells : cells in the sweep;  n_skipped : finished before this call (not recomputed)
    n_run : run by this call;  failed : label -> error of the cells that failed
    summary : the statistics (:func:`pgnss_graph.evaluation.sweep_stats.summarise`)
    seconds : wall time of this call
    """

    out_dir: Path
    rows: list[dict]
    n_cells: int
    n_skipped: int
    n_run: int
    failed: dict[str, str]
    summary: dict
    seconds: float

    @property
    def complete(self) -> bool:
        return not self.failed


# -- on the workers ---------------------------------------------------------------------------------

def prepare_dataset(scenario_file: Path, config=None) -> str:
    """A data-set task: simulate the scenario (unless cached) and, given a run ``config`` whose
    methods use the LiDAR, record its LiDAR pass into the cache. Returns the data set's folder."""
    from ..pipeline.dataset import load_dataset, simulated_dataset
    from ..pipeline.stages import Stages

    d = simulated_dataset(Path(scenario_file), lambda stage, f: None)
    if config is not None:
        # best effort: a data set without usable LiDAR frames is the cells' business (a cell of
        # wls needs none; one of fusion reports the LiDAR's error as its own)
        try:
            data = load_dataset(config)
            if data.has_lidar:
                Stages(config, data, lambda stage, f: None).recording()
        except PgnssError as exc:
            log.info("%s: no LiDAR pass recorded (%s)", scenario_file, exc)
    return str(d)


def read_cell_rows(cell: Cell, folder: Path, cell_s: float | None = None,
                   cell_cpu_s: float | None = None) -> list[dict]:
    """The table rows of a finished run folder: one per trajectory in its ``metrics.json``."""
    metrics = json.loads((folder / "metrics.json").read_text())
    rows = []
    for name, m in metrics["methods"].items():
        rows.append(_row(cell, name, "ok", str(cell.folder), h_mean_m=m.get("h_mean_m"),
                         h_p95_m=m.get("h_p95_m"), h_rms_m=m.get("h_rms_m"), availability=m.get("availability"),
                         n_epochs=m.get("n_epochs"), runtime_s=m.get("runtime_s"), cell_s=cell_s,
                         cell_cpu_s=cell_cpu_s))
    return rows


def run_cell(cell: Cell, sweep_dir: Path) -> list[dict]:
    """A cell task: ``pgnss run`` of the cell's one method into its folder, then the marker.

    Returns the cell's table rows. A failure is returned as one 'failed' row (no marker: a rerun
    tries the cell again), with the traceback in the folder's ``error.txt``.
    """
    from ..pipeline.run import RunPipeline

    folder = Path(sweep_dir) / cell.folder
    # an unfinished cell's folder is this sweep's own: whatever an earlier attempt left (a stale
    # marker of other settings, half a run folder, an error.txt) goes, so the run starts clean
    if folder.is_dir() and not folder.is_symlink():
        shutil.rmtree(folder)
    elif folder.exists():
        folder.unlink()
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        res = RunPipeline(cell.config, folder).run()
    except Exception as exc:  # noqa: BLE001 -- any failure is this cell's, the sweep goes on
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_write(folder / "error.txt") as f:
            f.write(traceback.format_exc())
        return [_row(cell, cell.method, "failed", str(cell.folder), error=_one_line(exc),
                     cell_s=time.perf_counter() - t0)]
    dt = time.perf_counter() - t0
    if res.errors:
        why = "; ".join(f"{k}: {v}" for k, v in res.errors.items())
        return [_row(cell, cell.method, "failed", str(cell.folder), error=_one_line(why), cell_s=dt)]
    rows = read_cell_rows(cell, folder, dt, time.process_time() - c0)
    write_json(folder / MARKER, {"key": cell.key, "label": cell.label, "pgnss_graph": __version__,
                                 "cell_s": round(dt, 3), "rows": rows})  # last: the cell is finished
    return rows


def _cell_task(cell: Cell, sweep_dir: str, dataset_dir: str | None, runner: CellRunner | None) -> list[dict]:
    # ``dataset_dir`` is the data-set task's result: passing it makes this task wait for it
    return (runner or run_cell)(cell, Path(sweep_dir))


# -- on the client ----------------------------------------------------------------------------------

def finished_rows(cell: Cell, sweep_dir: Path) -> list[dict] | None:
    """The rows of a finished cell (its marker present, with this cell's key), else None."""
    marker = Path(sweep_dir) / cell.folder / MARKER
    try:
        m = json.loads(marker.read_text())
    except (OSError, ValueError):
        return None
    return m.get("rows") if isinstance(m, dict) and m.get("key") == cell.key else None


def check_sweep_folder(out: str | Path, flag: str | None = None) -> Path:
    """Raise :class:`OutputError` unless ``out`` can hold a sweep: writable, and empty or a
    previous sweep's folder (it has ``sweep.json``)."""
    out = Path(out)
    check_writable_folder(out, flag)
    if out.is_dir() and any(out.iterdir()) and not (out / "sweep.json").is_file():
        raise OutputError(out, "exists, is not empty and is not a sweep folder (no sweep.json): "
                               "choose another folder", flag)
    return out


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[object]:
    """A ``distributed.Client``: on the cluster at ``scheduler`` (an address such as
    ``tcp://host:8786``), else on a new ``LocalCluster`` of ``workers`` processes (default: one
    per core), one thread each (the estimators are single-threaded Python: threads would share
    one interpreter lock)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise PgnssError(f"--scheduler {scheduler}: cannot connect ({_one_line(exc)})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # the cluster's start and close are a screen of INFO lines: keep its warnings and errors
    dlog = logging.getLogger("distributed")
    level = dlog.level
    dlog.setLevel(logging.WARNING)
    try:
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                          silence_logs=logging.WARNING) as cluster, Client(cluster) as client:
            try:
                yield client
            finally:
                _quiet_worker_shutdown(client)
    finally:
        dlog.setLevel(level)


def _silence_heartbeat() -> None:
    logging.getLogger("distributed.worker").setLevel(logging.CRITICAL)


def _quiet_worker_shutdown(client) -> None:
    """A LocalCluster closes its scheduler while a worker may still send a heartbeat, which that
    worker logs as an ERROR with a traceback after a sweep that went well (dask/distributed
    #7105, open). The sweep is over by now (every cell's outcome is in its folder), so the
    workers' own log is turned down for the shutdown only."""
    try:
        client.run(_silence_heartbeat)
    except Exception:  # a worker that is gone has nothing left to log
        pass


def run_sweep(spec: SweepSpec | str | Path, out_dir: str | Path, scheduler: str | None = None,
              workers: int | None = None, progress: Progress | None = None, where: str = "sweep",
              runner: CellRunner | None = None) -> SweepResult:
    """Run every unfinished cell of ``spec`` on Dask and write the sweep folder.

    Parameters
    ----------
    spec : the sweep (:func:`pgnss_graph.sweep.load_sweep`), or a sweep file's path or built-in name
    out_dir : the sweep folder; a previous one is resumed (finished cells are skipped)
    scheduler : address of a running Dask scheduler (its workers must see ``out_dir`` and the
        package); None: a ``LocalCluster`` on this machine
    workers : the LocalCluster's worker processes (default: one per core)
    progress : ``progress(stage, fraction)`` as data sets and cells finish
    where : how errors name the sweep file
    runner : the work of one cell (default :func:`run_cell`; tests inject faults through it)

    Raises
    ------
    ConfigError
        a cell's configuration is invalid (before anything runs)
    OutputError
        ``out_dir`` cannot hold a sweep
    """
    t0 = time.perf_counter()
    if not isinstance(spec, SweepSpec):
        from .spec import load_sweep

        spec, p = load_sweep(spec)
        where = str(p) if where == "sweep" else where
    progress = progress or (lambda stage, f: None)
    out = check_sweep_folder(out_dir).absolute()
    cells = expand_cells(spec, out, where)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "sweep.json", spec.model_dump(mode="json"))
    for c in cells:
        if c.scenario_file is not None and not c.scenario_file.exists():
            with atomic_write(c.scenario_file) as f:
                f.write(c.scenario_yaml)
    rows: dict[Cell, list[dict]] = {}
    for c in cells:
        got = finished_rows(c, out)
        if got is not None:
            rows[c] = got
    n_skipped = len(rows)
    todo = [c for c in cells if c not in rows]
    failed: dict[str, str] = {}
    if todo:
        log.info("%d of %d cells to run (%d finished before)", len(todo), len(cells), n_skipped)
        with dask_client(scheduler, workers) as client:
            _run_cells(client, todo, out, runner, rows, failed, cells, spec, progress)
    table = _table(cells, rows)
    _write_table(out / "cells.csv", table)
    rows_for_stats = table + pool_scenarios(table) if spec.pool_scenarios else table
    summary = summarise(rows_for_stats, spec.pairings, spec.level, epoch_errors=EpochErrors(out))
    from .report import write_summary

    write_summary(out, spec, summary, table, failed)
    return SweepResult(out, table, len(cells), n_skipped, len(todo), failed, summary, time.perf_counter() - t0)


def _run_cells(client, todo: list[Cell], out: Path, runner, rows, failed, cells, spec, progress) -> None:
    from distributed import as_completed

    first_cfg: dict[Path, object] = {}
    for c in todo:
        if c.scenario_file is not None and _uses_lidar_pass(c):
            first_cfg.setdefault(c.scenario_file, c.config)
    sims = {}
    for c in todo:
        f = c.scenario_file
        if f is not None and f not in sims:
            sims[f] = client.submit(prepare_dataset, f, first_cfg.get(f),
                                    key=f"dataset-{f.stem}-{uuid.uuid4().hex[:8]}")
    futures = {}
    for c in todo:
        # a key of its own: two cells may share a configuration key (identical run files)
        fut = client.submit(_cell_task, c, str(out), sims.get(c.scenario_file), runner,
                            key=f"cell-{c.method}-{uuid.uuid4().hex[:12]}")
        futures[fut] = c
    total = len(sims) + len(futures)
    done = 0
    progress(f"sweep: {len(sims)} data sets, {len(futures)} cells", 0.0)
    stage = f"sweep: {len(sims)} data sets, {len(futures)} cells"
    for fut in as_completed(list(sims.values()) + list(futures)):
        done += 1
        c = futures.get(fut)
        if c is not None:
            try:
                got = fut.result()
            except Exception as exc:  # noqa: BLE001 -- a lost worker, a failed data set, a fault
                dep = sims.get(c.scenario_file)
                why = _one_line(exc)
                if dep is not None and dep.status == "error":
                    why = f"data set: {why}"
                got = [_row(c, c.method, "failed", str(c.folder), error=why)]
            rows[c] = got
            if any(r["status"] != "ok" for r in got):
                failed[c.label] = "; ".join(r["error"] for r in got if r["error"])
                log.error("%s: %s", c.label, failed[c.label])
            _write_table(out / "cells.csv", _table(cells, rows))  # results land as they finish
        progress(stage, done / total)


class EpochErrors:
    """A table row -> its trajectory's per-epoch horizontal errors, from the cell folder's
    ``errors.csv`` (read once per folder; None where a folder has none, as one written before
    the file existed)."""

    def __init__(self, sweep_dir: Path) -> None:
        self.sweep_dir = Path(sweep_dir)
        self._cache: dict[str, dict | None] = {}

    def __call__(self, row: dict) -> tuple[np.ndarray, np.ndarray] | None:
        folder = str(row.get("folder") or "")
        if folder not in self._cache:
            path = self.sweep_dir / folder / "errors.csv"
            try:
                self._cache[folder] = read_epoch_errors(path) if folder and path.is_file() else None
            except PgnssError as exc:
                log.warning("%s", exc)  # the pair is then compared on its own means only
                self._cache[folder] = None
        got = self._cache[folder]
        return None if got is None else got.get(str(row["trajectory"]))


def _table(cells: list[Cell], rows: dict[Cell, list[dict]]) -> list[dict]:
    return [r for c in cells if c in rows for r in rows[c]]


def _row(cell: Cell, trajectory: str, status: str, folder: str, error: str = "", **metrics) -> dict:
    r = {k: None for k in COLUMNS}
    r.update(scenario=cell.scenario, seed=cell.seed, variant=cell.variant, method=cell.method,
             trajectory=trajectory, status=status, folder=folder, error=error)
    for k, v in metrics.items():
        r[k] = round(float(v), 3) if k in ("cell_s", "cell_cpu_s") and v is not None else v
    return r


def _write_table(path: Path, table: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in table:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in COLUMNS})
    with atomic_write(path) as f:
        f.write(buf.getvalue())


def read_table(path: str | Path) -> list[dict]:
    """``cells.csv`` back as rows (numbers as floats, empty cells as None)."""
    out = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row: dict = {}
            for k, v in r.items():
                if v == "":
                    row[k] = None
                elif k in ("h_mean_m", "h_p95_m", "h_rms_m", "availability", "runtime_s", "cell_s", "cell_cpu_s"):
                    row[k] = float(v)
                elif k in ("seed", "n_epochs"):
                    row[k] = int(v)
                else:
                    row[k] = v
            out.append(row)
    return out


def _one_line(exc) -> str:
    from ..errors import one_line

    text = one_line(exc) if isinstance(exc, BaseException) else " ".join(str(exc).split())
    if isinstance(exc, BaseException) and not isinstance(exc, (PgnssError, ConfigError)):
        text = f"{type(exc).__name__}: {text}"
    return text


__all__ = ["MARKER", "COLUMNS", "SweepResult", "prepare_dataset", "run_cell", "read_cell_rows", "finished_rows",
           "check_sweep_folder", "dask_client", "run_sweep", "read_table"]
