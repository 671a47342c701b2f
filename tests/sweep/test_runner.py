"""A real small sweep on a 2-worker LocalCluster: the table against the cell folders, the summary
against the table, and resuming: a failed cell and a cell whose marker is gone are run again,
nothing finished is."""

from __future__ import annotations

import time

import json
import math
import uuid
from pathlib import Path

import numpy as np
import pytest

from pgnss_graph.evaluation.sweep_stats import mean_ci
from pgnss_graph.sweep import load_sweep, read_table, run_sweep
from pgnss_graph.sweep.runner import MARKER, run_cell

# 2 seeds x 2 cheap methods on a 15-s drive without LiDAR (the simulation takes seconds, not a
# minute: the sweep's machinery is under test here, not the estimators)
TINY = """\
name: tiny
scenarios: [run_short_test.yaml]
seeds: [11, 12]
methods: [wls, fgo_batch]
fixed:
  scenario.vehicle.duration_s: 15
  scenario.lidar.enabled: false
  perception.enabled: false
pairings:
  - [fgo_batch, wls]
"""


def tiny_spec(tmp_path: Path):
    p = tmp_path / "tiny.yaml"
    p.write_text(TINY)
    return load_sweep(p)


def markers(out: Path) -> dict[str, int]:
    return {str(p.parent.relative_to(out)): p.stat().st_mtime_ns for p in out.glob(f"cells/**/{MARKER}")}


def test_a_small_sweep_on_two_workers(tmp_path):
    spec, path = tiny_spec(tmp_path)
    out = tmp_path / "sweep"
    res = run_sweep(spec, out, workers=2, where=str(path))
    assert res.complete and res.n_cells == 4 and res.n_run == 4 and res.n_skipped == 0
    table = read_table(out / "cells.csv")
    assert {(r["seed"], r["method"]) for r in table} == {(11, "wls"), (11, "fgo_batch"), (12, "wls"),
                                                         (12, "fgo_batch")}
    # every row is its cell folder's metrics.json, and every trajectory there has its row
    for folder in {r["folder"] for r in table}:
        metrics = json.loads((out / folder / "metrics.json").read_text())
        rows = {r["trajectory"]: r for r in table if r["folder"] == folder}
        assert set(rows) == set(metrics["methods"])
        for name, m in metrics["methods"].items():
            r = rows[name]
            assert r["status"] == "ok"
            for k in ("h_mean_m", "h_p95_m", "h_rms_m", "availability", "n_epochs"):
                assert r[k] == pytest.approx(m[k]), (folder, name, k)
        assert (out / folder / MARKER).is_file() and (out / folder / "config.yaml").is_file()
    # the two seeds are two data sets: different errors, a scenario file each
    wls = sorted(r["h_mean_m"] for r in table if r["trajectory"] == "wls")
    assert wls[0] != wls[1]
    assert len(list((out / "scenarios").glob("*.yaml"))) == 2
    # the summary is the table's statistics
    s = json.loads((out / "summary.json").read_text())
    fgo = next(m for m in s["means"] if m["trajectory"] == "fgo_batch")
    want = mean_ci([r["h_mean_m"] for r in table if r["trajectory"] == "fgo_batch"])
    assert fgo["h_mean_m"]["mean"] == pytest.approx(want.mean) and fgo["h_mean_m"]["hi"] == pytest.approx(want.hi)
    pair = s["pairs"][0]
    assert (pair["a"], pair["b"]) == ("fgo_batch", "wls") and pair["h_mean_m"]["n"] == 2
    assert "cannot fall below" in pair["h_mean_m"]["note"]
    # and on the epochs both have (each cell folder's errors.csv): the same two seeds, each side's
    # mean over the shared epochs (here every epoch either has, as both start at once)
    from pgnss_graph.evaluation.metrics import common_epoch_means
    from pgnss_graph.io.solution_files import read_epoch_errors

    common = []
    for seed in (11, 12):
        fa, fb = (next(r["folder"] for r in table if (r["seed"], r["trajectory"]) == (seed, n))
                  for n in ("fgo_batch", "wls"))
        ma, mb, n = common_epoch_means(read_epoch_errors(out / fa / "errors.csv")["fgo_batch"],
                                       read_epoch_errors(out / fb / "errors.csv")["wls"])
        assert n > 10
        common.append(ma - mb)
    assert pair["h_mean_common_m"]["diff"]["mean"] == pytest.approx(np.mean(common), abs=1e-3)
    assert (out / "means.png").stat().st_size > 1000
    assert "fgo_batch − wls" in (out / "summary.md").read_text()
    # a rerun recomputes nothing
    before = markers(out)
    again = run_sweep(spec, out, workers=2, where=str(path))
    assert again.n_skipped == 4 and again.n_run == 0 and markers(out) == before
    assert read_table(out / "cells.csv") == table


def flaky_runner(log_dir: Path, fail_method: str, fail_seed: int):
    """A cell runner that logs every attempt and fails the first attempt of one cell (a fault
    injected on a worker: a closure, so the workers receive it by value)."""

    def runner(cell, sweep_dir):
        tag = f"{cell.seed}-{cell.method}"
        (log_dir / f"{tag}.{uuid.uuid4().hex}").touch()
        flag = log_dir / f"failed-once-{tag}"
        if cell.method == fail_method and cell.seed == fail_seed and not flag.exists():
            flag.touch()
            raise RuntimeError("injected fault")
        return run_cell(cell, sweep_dir)

    return runner


def attempts(log_dir: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    for p in log_dir.glob("*-*.*"):
        out[p.name.split(".")[0]] = out.get(p.name.split(".")[0], 0) + 1
    return out


def test_a_failed_cell_is_reported_and_a_rerun_resumes(tmp_path):
    spec, path = tiny_spec(tmp_path)
    out, log_dir = tmp_path / "sweep", tmp_path / "attempts"
    log_dir.mkdir()
    runner = flaky_runner(log_dir, "fgo_batch", 12)
    res = run_sweep(spec, out, workers=2, where=str(path), runner=runner)
    assert not res.complete and list(res.failed) == ["run_short_test seed 12 [default] fgo_batch"]
    table = read_table(out / "cells.csv")
    bad = [r for r in table if r["status"] != "ok"]
    assert len(bad) == 1 and "RuntimeError: injected fault" in bad[0]["error"]
    assert all(r["h_mean_m"] is not None for r in table if r["status"] == "ok")
    assert len({r["folder"] for r in table if r["status"] == "ok"}) == 3  # the others went on
    assert "Failed cells" in (out / "summary.md").read_text()
    # a crash in the middle of a cell: its run folder may be complete, its marker is not there
    lost = out / "cells/run_short_test/default/seed11/wls" / MARKER
    lost.unlink()
    (lost.parent / "config.yaml").unlink()  # even half a run folder (no longer a run folder)
    (lost.parent / ".metrics.json.x1.part").write_text("{")
    before = markers(out)
    res2 = run_sweep(spec, out, workers=2, where=str(path), runner=runner)
    assert res2.complete and res2.n_skipped == 2 and res2.n_run == 2
    assert attempts(log_dir) == {"11-wls": 2, "11-fgo_batch": 1, "12-wls": 1, "12-fgo_batch": 2}
    after = markers(out)
    assert all(after[k] == v for k, v in before.items())  # the finished cells were not touched
    assert set(after) == set(before) | {"cells/run_short_test/default/seed11/wls",
                                        "cells/run_short_test/default/seed12/fgo_batch"}
    assert not (lost.parent / ".metrics.json.x1.part").exists() and (lost.parent / "config.yaml").exists()
    table = read_table(out / "cells.csv")
    assert all(r["status"] == "ok" for r in table) and len({r["folder"] for r in table}) == 4
    assert not math.isnan(json.loads((out / "summary.json").read_text())["pairs"][0]["h_mean_m"]["diff"]["mean"])



def dying_runner(log_dir: Path, method: str, seed: int):
    """A cell runner whose worker process dies (no exception, no cleanup) on the first attempt
    of one cell."""

    def runner(cell, sweep_dir):
        import os

        flag = log_dir / f"died-{cell.seed}-{cell.method}"
        if cell.method == method and cell.seed == seed and not flag.exists():
            flag.touch()
            os._exit(1)
        return run_cell(cell, sweep_dir)

    return runner


@pytest.mark.slow  # a worker's death and restart: ~20 s on a loaded machine
def test_a_lost_worker_costs_only_its_cell_and_an_existing_cluster_is_used(tmp_path):
    from distributed import LocalCluster

    spec, path = tiny_spec(tmp_path)
    spec.methods = spec.methods[:1]  # wls: 2 cells
    spec.pairings = []  # fgo_batch - wls has no fgo_batch now (a pairing no method writes is refused)
    out = tmp_path / "sweep"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        res = run_sweep(spec, out, scheduler=cluster.scheduler_address, where=str(path),
                        runner=dying_runner(tmp_path, "wls", 12))
        assert (tmp_path / "died-12-wls").exists()  # the worker did die
        # the nanny restarted the worker and the scheduler gave the cell to a live one
        assert res.complete and res.n_run == 2
        for _ in range(240):  # the restarted worker registers again when it is up (loaded machine)
            if len(cluster.scheduler.workers) == 2:
                break
            time.sleep(0.5)
        assert len(cluster.scheduler.workers) == 2
    assert {r["seed"] for r in read_table(out / "cells.csv") if r["status"] == "ok"} == {11, 12}
