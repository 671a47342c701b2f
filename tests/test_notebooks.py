"""The research notebooks run top to bottom on the short scenario (CI executes them).

Each notebook is executed with nbclient in a kernel that is this interpreter (the venv's
``python -m ipykernel_launcher``, from a kernelspec written for the test, so no kernelspec has to
be installed by hand and none elsewhere on the machine can take its place); the executed copy is
written to ``tmp_path``. The run folder and the figures go to ``tmp_path`` too
(``$PGNSS_NOTEBOOK_OUT``); the simulated data set and the LiDAR pass come from the usual cache
(``~/.cache/pgnss_graph`` or ``$PGNSS_CACHE_DIR``). Each notebook takes up to a minute or two with
a warm cache, hence ``slow``. The checks are on what the notebooks show (tables, figures, the
reproduction checks they print), never on how long anything took.
"""

from __future__ import annotations

import json
import math
import re
import sys
import time
from pathlib import Path

import nbformat
import pytest
from ipykernel.kernelspec import write_kernel_spec
from jupyter_client.kernelspec import KernelSpecManager
from nbclient import NotebookClient

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"


@pytest.fixture
def run_notebook(tmp_path, monkeypatch):
    """Execute a notebook of ``notebooks/``; returns (executed notebook, seconds)."""
    # ipykernel's own kernelspec, with this interpreter as the kernel's
    write_kernel_spec(tmp_path / "jupyter" / "kernels" / "python3")
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("PGNSS_NOTEBOOK_OUT", str(tmp_path / "runs"))
    assert KernelSpecManager().get_kernel_spec("python3").argv[0] == sys.executable

    def run(name: str):
        nb = nbformat.read(NB_DIR / name, as_version=4)
        client = NotebookClient(nb, timeout=900, kernel_name="python3",
                                resources={"metadata": {"path": str(NB_DIR)}})
        t0 = time.perf_counter()
        try:
            client.execute()
        finally:
            nbformat.write(nb, tmp_path / name)  # the executed copy, also when a cell failed
        return nb, time.perf_counter() - t0

    return run


def _outputs(nb):
    return [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]


def _check_ran(nb) -> None:
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.get("execution_count") for c in code), "a code cell did not run"
    errors = [o for o in _outputs(nb) if o.output_type == "error"]
    assert not errors, errors[0].get("ename", "") + ": " + errors[0].get("evalue", "")


def _n_png(nb) -> int:
    return sum("image/png" in o.get("data", {}) for o in _outputs(nb))


def _markdown(nb) -> str:
    return "\n".join(o["data"]["text/markdown"] for o in _outputs(nb) if "text/markdown" in o.get("data", {}))


def _stream(nb) -> str:
    return "".join(o.get("text", "") for o in _outputs(nb) if o.output_type == "stream")


def _row(markdown: str, first_cell: str, after: str = "") -> list[str]:
    """The cells of the first table row whose first cell is ``first_cell`` (after the text
    ``after``)."""
    for line in markdown[markdown.index(after):].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] == first_cell:
            return cells
    raise AssertionError(f"no table row {first_cell!r}")


def _number(cell: str) -> float:
    return float(cell.rstrip("%")) / (100.0 if cell.endswith("%") else 1.0)


def _table(markdown: str, header_start: str) -> list[list[str]]:
    """The body rows (cells) of the first table whose header line starts with ``header_start``
    (up to the next non-table line or the header of the next table: ``_markdown`` joins the
    outputs line by line)."""
    lines = markdown[markdown.index(header_start):].splitlines() + [""]
    rows = []
    for line, after in zip(lines[2:], lines[3:]):  # after the header and its separator
        if not line.startswith("|") or after.startswith("|---"):
            break
        rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


@pytest.mark.slow
def test_quick_start_notebook(run_notebook, tmp_path):
    nb, seconds = run_notebook("01_quick_start.ipynb")
    _check_ran(nb)
    # error over time, CDF, trajectories, city-model priors, NEES, a skyplot
    assert _n_png(nb) >= 6
    md = _markdown(nb)
    kinds = "| method | kind |"
    assert _row(md, "fusion_batch", kinds)[1] == "offline (looks ahead)"
    assert _row(md, "fusion_fixed_lag_filter", kinds)[1] == "online"
    table = "| method | H mean (m) |"
    fusion = [_number(c) for c in _row(md, "fusion_batch", table)[1:]]
    wls = [_number(c) for c in _row(md, "wls", table)[1:]]
    online = [_number(c) for c in _row(md, "fusion_fixed_lag_filter", table)[1:]]
    assert len(fusion) == 8 and all(math.isfinite(v) for v in fusion + wls + online)
    assert fusion[0] < wls[0] and online[0] < wls[0]  # mean horizontal error: the fusion beats the snapshot WLS
    assert fusion[6] == 1.0 and online[6] == 1.0  # availability
    drift = _row(md, "odometry drift (% of distance, 3D / horizontal)")[1].split(" / ")
    assert all(math.isfinite(float(x)) for x in drift)
    lidar = _row(md, "fgo_fixed_lag decisions (LiDAR + city model)")
    assert 0.0 < float(lidar[1]) <= 1.0 and 0.0 < float(lidar[2]) <= 1.0
    city = _row(md, "city-model ray casting (fusion navigator)")
    assert 0.0 < float(city[1]) <= 1.0 and 0.0 < float(city[2]) <= 1.0
    # the streamed navigator (live LiDAR, first half of the drive) reproduces the run's zero-delay output
    text = _stream(nb)
    assert "streamed zero-delay output equals the run's: True" in text
    assert "decided at: predicted pose (causal)" in text
    # the run folder went to the temporary directory, complete, without the UKF
    m = json.loads((tmp_path / "runs" / "short_test" / "metrics.json").read_text())
    assert m["complete"] and m["dataset"] == "short_test"
    assert "ukf" not in m["methods"] and {"fgo_batch", "fusion_batch"} <= set(m["causality"]["offline_look_ahead"])
    assert not list(NB_DIR.glob("**/metrics.json"))
    print(f"01_quick_start: {seconds:.1f} s")


@pytest.mark.slow
def test_nlos_analysis_notebook(run_notebook, tmp_path):
    nb, seconds = run_notebook("02_nlos_analysis.ipynb")
    _check_ran(nb)
    # three skyplots, the correction errors, the precision-recall plane
    assert _n_png(nb) >= 5
    assert len(list((tmp_path / "runs" / "short_test" / "notebook_plots").glob("skyplot_epoch*.png"))) == 3
    text = _stream(nb)
    assert "reproduce the run's: True" in text and "the re-run's own inputs reproduce its decisions: True" in text
    # a re-run with other thresholds decides at other predictions: nearly, not necessarily exactly,
    # the recomputed flags
    agree, n = (int(x) for x in re.search(r"agree with the re-run's on (\d+) of (\d+) signals", text).groups())
    assert n > 100 and agree >= 0.9 * n
    md = _markdown(nb)
    corr = _row(md, "all")  # correction errors over every corrected signal
    assert int(corr[1]) > 0 and math.isfinite(float(corr[4]))
    sweep = _row(md, "0", "precision / recall")  # margin 0: precision / recall per deficit threshold
    pr = [tuple(float(x) for x in c.split(" / ")) for c in sweep[1:]]
    assert len(pr) == 8 and all(0.0 < p <= 1.0 and 0.0 < r <= 1.0 for p, r in pr)
    lidar = _row(md, "LiDAR top edges (+ C/N0), fgo_fixed_lag")
    city = _row(md, "city model, fusion navigator")
    for row in (lidar, city, _row(md, "city model, at the fgo_fixed_lag predictions")):
        assert 0.0 < float(row[1]) <= 1.0 and 0.0 < float(row[2]) <= 1.0
    either = _row(md, "either (OR)")
    assert float(either[2]) >= max(float(lidar[2]), float(city[2]))  # recall of the union
    print(f"02_nlos_analysis: {seconds:.1f} s")


def _mean_p95(cell: str) -> tuple[float, float]:
    mean, p95 = (float(x) for x in cell.replace("(configured)", "").split(" / "))
    return mean, p95


@pytest.mark.slow
def test_estimator_comparison_notebook(run_notebook, tmp_path):
    nb, seconds = run_notebook("03_estimator_comparison.ipynb")
    _check_ran(nb)
    # UKF vs graph error over time and CDF, latency, lag sweep, kernel ablation
    assert _n_png(nb) >= 5
    md = _markdown(nb)
    table = "| method | H mean (m) |"
    for name in ("ukf", "fusion_fixed_lag", "fusion_fixed_lag_filter", "fusion_batch", "fgo_batch",
                 "fgo_fixed_lag_filter", "wls"):
        row = [_number(c) for c in _row(md, name, table)[1:]]
        assert len(row) == 8 and all(math.isfinite(v) for v in row[:7]), name
    assert _number(_row(md, "fusion_fixed_lag_filter", table)[7]) == 1.0  # availability
    # the UKF's start reports nothing (it waits for fixes consistent with their pseudoranges:
    # 71 % available on this drive with the hilly physics, 80-90 % before)
    assert 0.5 < _number(_row(md, "ukf", table)[7]) < 1.0
    # filter vs filter and smoother vs smoother, on their common epochs
    pairs = "| a | b | epochs |"
    ff = _row(md, "fusion_fixed_lag_filter", pairs)
    ss = _row(md, "fusion_fixed_lag", pairs)
    assert ff[1] == "ukf" and ss[1] == "fusion_batch"
    for row in (ff, ss):
        assert int(row[3]) > 20 and all(math.isfinite(float(c)) for c in row[4:8])
    # per-epoch latency: reported for the online estimators, not for snapshot and batch solutions
    lat = "| method | latency p50 (ms) |"
    for name in ("fgo_fixed_lag_filter", "fusion_fixed_lag_filter", "ukf"):
        r = _row(md, name, lat)
        assert math.isfinite(float(r[1])) and math.isfinite(float(r[2])) and r[-1] == "online", name
    assert _row(md, "fgo_batch", lat)[1:3] == ["–", "–"] and _row(md, "fgo_batch", lat)[-1] == "offline (looks ahead)"
    # the lag sweep: six lags and the batch, finite errors and latencies
    lag = _table(md, "| lag (s) |")
    assert [r[0] for r in lag] == ["1", "2", "5", "10", "20", "30", "batch (∞)"]
    assert all(math.isfinite(float(r[1])) and math.isfinite(float(r[2])) for r in lag)
    assert all(math.isfinite(float(r[4])) and math.isfinite(float(r[7])) for r in lag[:-1])
    # the kernel ablation: every kernel, finite errors in every column, the configured kernel marked once each
    kern = _table(md, "| kernel |")
    assert {r[0].split()[0] for r in kern} == {"none", "huber", "cauchy", "dcs"} and len(kern) == 8
    for col in (1, 2, 4, 5):
        for r in kern:
            mean, p95 = _mean_p95(r[col])
            assert 0.0 < mean <= p95 and math.isfinite(p95)
        assert sum("(configured)" in r[col] for r in kern) == 1
    text = _stream(nb)
    assert "reproduces fgo_fixed_lag" in text
    assert "re-solved with the configured kernel" in text and "re-solved with the matches held" in text
    assert "fully observable" in text and "unobservable: translation_e" in text
    assert not list(NB_DIR.glob("**/metrics.json")) and not (tmp_path / "runs").exists()  # writes nothing
    print(f"03_estimator_comparison: {seconds:.1f} s")
