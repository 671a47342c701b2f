"""The ``pgnss`` command line: a thin layer over library functions.

Heavy modules are imported inside the commands so that ``pgnss spp`` never loads GTSAM or
Open3D. Every :class:`~pgnss_graph.errors.PgnssError` becomes a one-line message on stderr and
exit code 1; an unexpected exception keeps its traceback (that is a bug to report).
"""

from __future__ import annotations

import logging
import math
import sys
import time
from pathlib import Path
from typing import Optional

import typer

from . import __version__
from .errors import PgnssError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Perception-aided GNSS positioning in urban canyons.")


def _check_number(flag: str, value: float | None, ok, what: str) -> None:
    """A numeric flag must be finite and satisfy ``ok`` (None: not given)."""
    if value is not None and not (math.isfinite(value) and ok(value)):
        raise PgnssError(f"{flag} must be {what}, not {value:g}")


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"pgnss_graph {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_version_callback,
                                       is_eager=True, help="Print the version and exit."),
          verbose: bool = typer.Option(False, "--verbose", "-v", help="Log more detail.")) -> None:
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="%(levelname)s: %(message)s", stream=sys.stderr)


@app.command()
def spp(
    obs: Path = typer.Argument(..., help="Rover RINEX observation file (2.00-3.05)."),
    nav: list[Path] = typer.Argument(..., help="RINEX navigation file(s); several are merged."),
    base: Optional[Path] = typer.Option(None, "--base", help="Base RINEX observation file (DGNSS)."),
    base_pos: Optional[str] = typer.Option(None, "--base-pos", help="Base ECEF position X,Y,Z (m); "
                                           "default: the base header's APPROX POSITION XYZ."),
    systems: str = typer.Option("G,E,C,J", "--systems", help="Constellations, e.g. G,C."),
    method: str = typer.Option("", "--method", help="ls, wls or dgnss (default: dgnss with --base, "
                               "else wls)."),
    elev_mask: Optional[float] = typer.Option(None, "--elev-mask", help="Elevation mask, degrees "
                                              "(default 15)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Solution CSV (default: "
                                       "<obs name>_<method>.csv in the current folder)."),
    pos: Optional[Path] = typer.Option(None, "--pos", help="Also write an RTKLIB-style .pos file."),
    truth: Optional[str] = typer.Option(None, "--truth", help="Ground truth to evaluate against "
                                        "(file or lat,lon,h)."),
) -> None:
    """Single-point (LS/WLS) or code-differential (DGNSS) positions for every rover epoch."""
    from .gnss.pipeline import parse_systems, parse_xyz, snapshot_from_files
    from .io.solution_files import check_writable_file, write_pos, write_solution_csv

    t0 = time.perf_counter()
    m = method or ("dgnss" if base else "wls")
    if m not in ("ls", "wls", "dgnss"):
        raise PgnssError(f"--method must be ls, wls or dgnss, not {m!r}")
    _check_number("--elev-mask", elev_mask, lambda v: 0 <= v < 90, "an elevation in degrees, 0 <= DEG < 90")
    try:
        bpos = parse_xyz(base_pos) if base_pos else None
    except PgnssError as exc:
        raise PgnssError(f"--base-pos: {exc}") from None
    out = out or Path(f"{obs.stem}_{m}.csv")
    check_writable_file(out, "--out")  # every destination before anything is written
    if pos:
        check_writable_file(pos, "--pos")
        if pos.absolute() == out.absolute():
            raise PgnssError(f"--pos {pos}: is the --out file too; give the .pos another name")
    truth_traj = None
    if truth:  # read before anything is computed or written
        from .evaluation.trajectory_io import read_trajectory
        truth_traj = read_trajectory(truth, truth=True)
    run = snapshot_from_files(obs, nav, method=m, systems=parse_systems(systems),
                              elev_mask_deg=elev_mask, base_obs_path=base, base_pos_ecef_m=bpos)
    sol = run.solution
    write_solution_csv(out, sol.week, sol.tow_s, sol.status, sol.pos_ecef_m, sol.n_sat, sol.hdop)
    written = [str(out)]
    if pos:
        inputs = [str(obs)] + [str(n) for n in nav] + ([str(base)] if base else [])
        write_pos(pos, sol.week, sol.tow_s, sol.status, sol.pos_ecef_m, sol.n_sat, sol.cov_ecef_m2,
                  inputs, {"dgnss": "dgps"}.get(m, "single"))
        written.append(str(pos))
    n_un = int((~sol.available).sum())
    typer.echo(f"{m}: {sol.n_epochs} epochs, {sol.n_epochs - n_un} with a solution "
               f"({100 * sol.availability:.1f} %), systems {''.join(sol.clock_systems)}, "
               f"{time.perf_counter() - t0:.2f} s")
    if n_un:
        reasons: dict[str, int] = {}
        for r in sol.reason[~sol.available]:
            key = r.split(" (")[0]
            reasons[key] = reasons.get(key, 0) + 1
        for r, c in sorted(reasons.items(), key=lambda kv: -kv[1]):
            typer.echo(f"  unavailable: {c} x {r}")
    typer.echo("wrote " + ", ".join(written))
    if truth_traj is not None:
        from .evaluation.metrics import evaluate
        from .evaluation.report_text import stats_table
        from .trajectory import Trajectory
        est = Trajectory(sol.week * 604800.0 + sol.tow_s, sol.pos_ecef_m, sol.available)
        typer.echo(stats_table({m: evaluate(est, truth_traj)}))


@app.command("eval")
def eval_cmd(
    estimate: Path = typer.Argument(..., help="Solution CSV, RTKLIB .pos, or TUM file."),
    truth: str = typer.Argument(..., help="Ground truth: CSV (TST, truth.csv, solution CSV), "
                                ".pos, TUM, a file with one point, or lat,lon,h / x,y,z."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write the statistics as JSON."),
    enu_origin: Optional[str] = typer.Option(None, "--enu-origin", help="lat,lon,h of the ENU "
                                             "origin of TUM files."),
    max_dt: Optional[float] = typer.Option(None, "--max-dt", help="Largest time difference (s) "
                                           "between an estimate and a truth epoch."),
) -> None:
    """Errors of an estimate against ground truth: mean/std/RMS/median/95th/max, availability."""
    from .evaluation.metrics import evaluate
    from .evaluation.report_text import stats_table
    from .evaluation.trajectory_io import read_trajectory, static_point

    _check_number("--max-dt", max_dt, lambda v: v > 0, "a positive number of seconds")
    if out:
        from .io.solution_files import check_writable_file
        check_writable_file(out, "--out")
    origin = static_point(enu_origin, "--enu-origin").pos_ecef_m[0] if enu_origin else None
    est = read_trajectory(estimate, enu_origin_ecef_m=origin)
    tr = read_trajectory(truth, enu_origin_ecef_m=origin, truth=True)
    stats = evaluate(est, tr, max_dt_s=max_dt)
    if stats.n_epochs == 0:
        raise PgnssError(f"{estimate} and {truth} share no epoch: check the time spans")
    typer.echo(stats_table({estimate.stem: stats}))
    if out:
        from .io.solution_files import write_json
        write_json(out, {"estimate": str(estimate), "truth": str(truth), **stats.as_dict()})
        typer.echo(f"wrote {out}")


@app.command()
def simulate(
    scenario: Optional[Path] = typer.Argument(None, help="Scenario YAML (default: the built-in "
                                              "urban canyon, configs/urban_canyon.yaml)."),
    out: Path = typer.Option(..., "--out", help="Output folder (must not exist or be empty)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars."),
) -> None:
    """Simulate a scenario and write its data set (RINEX, ROS2 bag, GeoJSON, truth)."""
    from .sim.scenario import load_scenario
    from .sim.simulate import simulate as run_simulation

    from .io.solution_files import check_writable_folder

    check_writable_folder(out, "--out")
    sc = load_scenario(scenario)
    summary = _with_progress(lambda cb: run_simulation(sc, out, cb), quiet,
                             {"world": "building the world", "gnss": "GNSS signals",
                              "lidar": "LiDAR + IMU"})
    typer.echo(f"{sc.name}: {summary.duration_s:.0f} s, {summary.distance_m:.0f} m driven, "
               f"{summary.n_gnss_epochs} GNSS epochs, {summary.n_lidar_frames} LiDAR frames "
               f"(min {summary.min_points_per_frame} points), NLOS {100 * summary.nlos_share:.0f} % "
               f"of tracked signals, {summary.runtime_s:.0f} s")
    typer.echo(f"wrote {summary.out_dir}")


@app.command()
def run(
    config: Optional[Path] = typer.Argument(None, help="Run configuration YAML (default: the "
                                            "built-in urban-canyon scenario)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Run folder (default: runs/<name>-<time>)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars."),
) -> None:
    """The main job: every estimator on one dataset, evaluated, with a report."""
    from .config import load_run_config
    from .evaluation.report_text import stats_table
    from .pipeline import RunPipeline

    cfg = load_run_config(config)
    if out is not None:
        from .pipeline.outputs import check_run_folder
        check_run_folder(out, "--out")
    out = out or Path("runs") / f"{cfg.run_name}-{time.strftime('%Y%m%d-%H%M%S')}"
    result = _with_progress(lambda cb: RunPipeline(cfg, out, cb).run(), quiet, {})
    if result.stats:
        typer.echo(stats_table(result.stats))
    else:
        for name, m in result.metrics["methods"].items():
            typer.echo(f"{name:15s} availability {100 * m['availability']:.1f} %  ({m['n_epochs']} epochs)")
    typer.echo(f"wrote {out} (report.md, metrics.json, plots/, trajectories/)")
    if not result.complete:
        for name, why in result.errors.items():
            typer.echo(f"error: {name}: {why}", err=True)
        raise PgnssError(f"run incomplete: {len(result.errors)} method(s) failed (see {out}/report.md)")


@app.command()
def sweep(
    sweep_file: Path = typer.Argument(..., help="Sweep YAML (scenarios x seeds x overrides x methods), or "
                                      "a built-in name (sweep_seeds, sweep_lag, sweep_like_for_like, "
                                      "sweep_dd_covariance, sweep_family)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Sweep folder; rerunning into it skips the "
                                       "finished cells (default: runs/sweep-<name>)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Local worker processes (default: one "
                                          "per core)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Address of a running Dask "
                                            "scheduler (tcp://host:8786) instead of a local cluster."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Evaluation at scale: every cell of a sweep on Dask, with confidence intervals across seeds."""
    from .sweep import load_sweep, run_sweep
    from .sweep.runner import check_sweep_folder

    if workers is not None and workers < 1:
        raise PgnssError(f"--workers must be a positive number of processes, not {workers}")
    if workers is not None and scheduler:
        raise PgnssError("--workers sizes a local cluster; a --scheduler's cluster has its own workers")
    spec, path = load_sweep(sweep_file)
    out = out or Path("runs") / f"sweep-{spec.name}"
    check_sweep_folder(out, "--out")
    res = _with_progress(lambda cb: run_sweep(spec, out, scheduler, workers, cb, str(path)), quiet, {})
    typer.echo(f"{res.n_cells} cells: {res.n_skipped} finished before, {res.n_run} run, "
               f"{len(res.failed)} failed ({res.seconds:.0f} s)")
    for m in res.summary["means"]:
        e = m["h_mean_m"]
        ci = f" ± {(e['hi'] - e['lo']) / 2:.2f}" if e["n"] > 1 else ""
        typer.echo(f"  {m['scenario']} [{m['variant']}] {m['trajectory']:24s} {e['mean']:7.2f}{ci} m "
                   f"({e['n']} seeds)")
    typer.echo(f"wrote {out} (cells.csv, summary.md, means.png, cells/)")
    if not res.complete:
        for name, why in res.failed.items():
            typer.echo(f"error: {name}: {why}", err=True)
        raise PgnssError(f"sweep incomplete: {len(res.failed)} cell(s) failed (rerun to retry them)")


@app.command()
def stream(
    config: Optional[Path] = typer.Argument(None, help="Run configuration YAML or a built-in name "
                                            "(default: the built-in urban canyon)."),
    method: str = typer.Option("fusion", "--method", help="fusion (GNSS + LiDAR + city model), gnss "
                               "(GNSS factors, LiDAR NLOS decisions) or ukf."),
    out: str = typer.Option("-", "--out", help="CSV file, or - for standard output."),
    realtime: bool = typer.Option(False, "--realtime", help="Pace the replay at the data's own clock."),
    speed: float = typer.Option(1.0, "--speed", help="With --realtime: this many times faster."),
    smoothed: bool = typer.Option(False, "--smoothed", help="Also write the lag-smoothed estimates."),
    until: Optional[float] = typer.Option(None, "--until", help="Stop this many seconds into the data."),
) -> None:
    """Stream a data set through the causal navigator: one CSV line per epoch, flushed."""
    from . import api
    from .navigation.stream import stream as run_stream

    if method not in ("fusion", "gnss", "ukf"):
        raise PgnssError(f"--method must be fusion, gnss or ukf, not {method!r}")
    _check_number("--speed", speed, lambda v: v > 0, "a positive number")
    _check_number("--until", until, lambda v: v > 0, "a positive number of seconds")
    if out != "-":
        from .io.solution_files import check_writable_file
        check_writable_file(out, "--out")
    ds = api.load_dataset(config)
    nav = api.ukf(ds) if method == "ukf" else api.navigator(ds, method)
    t_end = None if until is None else ds.gnss().events[0].t_s + until
    events = ds.events(t_end_s=t_end)
    if out == "-":
        n = run_stream(nav, events, sys.stdout, realtime, smoothed, speed)
    else:  # written line by line, as a log: ``tail -f`` follows it
        try:
            f = open(out, "w", newline="\n")
        except OSError as exc:
            raise PgnssError(f"{out}: cannot write ({exc.strerror})") from None
        with f:
            n = run_stream(nav, events, f, realtime, smoothed, speed)
    typer.echo(f"{method}: {n} estimates", err=True)


@app.command()
def calibrate(
    configs: Optional[list[Path]] = typer.Argument(None, help="Run configurations with LiDAR, city model "
                                                   "and ground truth, pooled (default: the two "
                                                   "calibration canyons, configs/run_calibration_canyon*.yaml)."),
    out: Path = typer.Option(Path("match_covariance.yaml"), "--out", help="YAML fragment to write."),
    run_dir: Optional[Path] = typer.Option(None, "--run-dir", help="Folder of the fusion runs "
                                           "(default: runs/calibrate-<time>)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bars."),
) -> None:
    """Fit the city-model match covariance so that its NEES is consistent against the truth."""
    from .calibrate import calibrate as run_calibration
    from .config import CONFIG_DIR, load_run_config
    from .io.solution_files import atomic_write, check_writable_file, check_writable_folder

    check_writable_file(out, "--out")
    if run_dir is not None:
        check_writable_folder(run_dir, "--run-dir")
    srcs = configs or [CONFIG_DIR / "run_calibration_canyon.yaml", CONFIG_DIR / "run_calibration_canyon_b.yaml"]
    cfgs = [load_run_config(p) for p in srcs]
    run_dir = run_dir or Path("runs") / f"calibrate-{time.strftime('%Y%m%d-%H%M%S')}"
    res = _with_progress(lambda cb: run_calibration(cfgs, run_dir, cb), quiet, {})
    cb, ca = res.consistency_before, res.consistency_after
    typer.echo(f"{res.n_matches} accepted matches; 95 % band of the mean NEES {ca['band']}")
    typer.echo(f"before: {res.before.model_dump()}  NEES {cb['nees_mean']}")
    typer.echo(f"after:  {res.after.model_dump()}  NEES {ca['nees_mean']}")
    with atomic_write(out) as f:
        f.write(res.as_yaml(" ".join(str(p) for p in srcs)))
    typer.echo(f"wrote {out} (fusion runs in {run_dir})")


@app.command("dd-consistency")
def dd_consistency_cmd(
    config: Path = typer.Argument(..., help="Run configuration of a data set with a base station "
                                  "(e.g. configs/hk_klt_20210610.yaml)."),
    model: Optional[list[str]] = typer.Option(None, "--model", help="Variance model(s) to score "
                                              "(default: herrera and snr)."),
    split: Optional[list[str]] = typer.Option(None, "--split", help="Calibration epochs: first, last "
                                              "(half of the drive) or alternate (default: all three)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Also write the tables to this Markdown file."),
) -> None:
    """Which pseudorange variance model fits the data set's double differences (no truth needed)."""
    from .analysis.dd_covariance import SPLITS, consistency_table, dd_consistency
    from .config import load_run_config
    from .gnss.weighting import VARIANCE_MODELS
    from .io.solution_files import atomic_write, check_writable_file

    if out is not None:
        check_writable_file(out, "--out")
    res = dd_consistency(load_run_config(config), tuple(model or VARIANCE_MODELS), tuple(split or SPLITS))
    text = "\n\n".join(f"## calibration epochs: {sp}\n\n{consistency_table(rows)}" for sp, rows in res.items())
    typer.echo(text)
    if out is not None:
        with atomic_write(out) as f:
            f.write(text + "\n")
        typer.echo(f"wrote {out}", err=True)


@app.command("family")
def family_cmd(
    run_dirs: list[Path] = typer.Argument(..., help="Run folders of the scenario family's members "
                                          "(written by `pgnss run configs/run_family_*.yaml`)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Also write the table to this Markdown file."),
) -> None:
    """The scenario family's table against issue 17's bounds; exit code 1 when a bound is missed."""
    from .analysis.family import family_table, read_member
    from .io.solution_files import atomic_write, check_writable_file

    if out is not None:
        check_writable_file(out, "--out")
    rows = [read_member(d) for d in run_dirs]
    text = family_table(rows)
    typer.echo(text)
    if out is not None:
        with atomic_write(out) as f:
            f.write(text + "\n")
        typer.echo(f"wrote {out}", err=True)
    if any(v is False for r in rows for v in r.checks.values()):
        raise typer.Exit(1)


class PlainProgress:
    """Progress as plain lines for logs (CI, ``nohup``, a notebook cell): one line when a stage
    starts and every ~10 % of it, with the elapsed and the estimated remaining time, flushed."""

    def __init__(self, stream=None, names: dict[str, str] | None = None, step: float = 0.1) -> None:
        self.stream = stream or sys.stderr
        self.names = names or {}
        self.step = step
        self.stage: str | None = None
        self.t0 = time.perf_counter()
        self.t_stage = self.t0
        self.next = 0.0

    def __call__(self, stage: str, frac: float) -> None:
        now = time.perf_counter()
        if stage != self.stage:
            self.stage, self.t_stage, self.next = stage, now, self.step
            self._line(f"{self.names.get(stage, stage)}: started")
            return
        if frac >= self.next - 1e-9 and frac > 0:
            el = now - self.t_stage
            eta = el * (1.0 - frac) / frac
            self._line(f"{self.names.get(stage, stage)}: {100 * frac:3.0f} %  elapsed {el:6.1f} s"
                       f"  remaining ~{eta:6.1f} s")
            while self.next <= frac + 1e-9:
                self.next += self.step

    def _line(self, text: str) -> None:
        print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=self.stream, flush=True)


def _with_progress(work, quiet: bool, stages: dict[str, str]):
    """Run ``work(callback)`` with one rich progress bar per stage on a terminal, plain lines
    (``PlainProgress``) elsewhere; ``quiet``: nothing."""
    if quiet:
        return work(lambda stage, frac: None)
    if not sys.stderr.isatty():
        return work(PlainProgress(sys.stderr, stages))
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description:<20}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeElapsedColumn(), transient=True) as prog:
        tasks: dict[str, int] = {}

        def cb(stage: str, frac: float) -> None:
            if stage not in tasks:
                for t in tasks.values():
                    prog.update(t, completed=100)
                tasks[stage] = prog.add_task(stages.get(stage, stage), total=100)
            prog.update(tasks[stage], completed=100 * frac)

        return work(cb)


def _click_error_class() -> type[Exception]:
    """Click's ``ClickException`` (typer >= 0.28 vendors click, older versions use click's own)."""
    return next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")


def main() -> None:
    """Console-script entry point: clean messages and exit codes for expected errors.

    A :class:`PgnssError` is one ``error:`` line and exit code 1; a command-line usage error
    (unknown option, a flag that is not a number, a missing argument) one ``error:`` line and
    exit code 2, as usual for command lines.
    """
    click_error = _click_error_class()
    try:
        rv = app(standalone_mode=False)
    except PgnssError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except click_error as exc:
        if type(exc).__name__ != "NoArgsIsHelpError":  # else the help is already printed
            ctx = getattr(exc, "ctx", None)
            hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
            typer.echo(f"error: {' '.join(exc.format_message().split())}{hint}", err=True)
        sys.exit(exc.exit_code)
    except (KeyboardInterrupt, typer.Abort):
        typer.echo("interrupted", err=True)
        sys.exit(130)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
