"""Hostile input (issue 12): every bad input a user can give a command is one ``error:`` line.

Each case runs ``pgnss`` (in-process through ``cli.main``, a few in a subprocess) on a hostile
file, configuration, flag or output path and checks: exit code 1, the last line of stderr starts
with ``error:`` and names the culprit (file, key or flag), no traceback, and nothing written (no
file appears anywhere under the test folder). A documented degradation (a truncated RINEX file
read up to its last complete record, repeated truth epochs dropped once) instead exits 0 with its
warning and writes a complete output.

Hostile files are derived from the real sample data (skipped when it is absent): truncated,
garbled or rewritten copies in ``tmp_path``. ``pgnss run`` / ``stream`` / ``calibrate`` cases must
fail at validation: a simulation or an estimator starting is itself a failure (guards below), so
the file runs in seconds.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import data_path

GSI = ("gsi-static-2005",)
TST = ("hk-tst-20190428",)


@dataclass
class Result:
    code: int
    out: str
    err: str

    @property
    def last_err(self) -> str:
        lines = [ln for ln in self.err.splitlines() if ln.strip()]
        return lines[-1] if lines else ""


class Files:
    """Hostile inputs, built on first use (a case builds only what it names)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.cwd = root / "cwd"
        self.cwd.mkdir()
        (self.cwd / "notes.txt").write_text("a user's file: never deleted, never overwritten\n")
        self._cache: dict[str, Path] = {}

    def __getitem__(self, name: str) -> str:
        if name not in self._cache:
            self._cache[name] = getattr(self, "make_" + name)()
        return str(self._cache[name])

    def _write(self, name: str, data: str | bytes) -> Path:
        p = self.root / "in" / name
        p.parent.mkdir(exist_ok=True)
        if isinstance(data, bytes):
            p.write_bytes(data)
        else:
            p.write_text(data)
        return p

    # -- the real files ------------------------------------------------------------------------
    def make_obs(self):
        return data_path(*GSI, "07590920.05o")

    def make_nav(self):
        return data_path(*GSI, "07590920.05n")

    def make_base(self):
        return data_path(*GSI, "30400920.05o")

    def make_other_day_nav(self):
        return data_path("japan-static-2024", "base.nav")

    def make_truth(self):
        return data_path(*TST, "groundTruth_TST.csv")

    def _lines(self, key: str) -> list[str]:
        return Path(self[key]).read_text().splitlines(keepends=True)

    def _header_end(self, lines: list[str]) -> int:
        return next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln) + 1

    # -- RINEX (and _rinex_variants below) -------------------------------------------------------
    def make_obs_bad_types(self):
        lines = self._lines("obs")
        i = next(k for k, ln in enumerate(lines) if "TYPES OF OBSERV" in ln)
        lines[i] = "   abc" + lines[i][6:]
        return self._write("badtypes.obs", "".join(lines))

    def make_obs_bad_epoch(self):
        """A garbled epoch line in the middle: strict structure, not a dropped field."""
        lines = self._lines("obs")
        h = self._header_end(lines)
        lines[h] = " 05  4  2 garbage here " + lines[h][24:]
        return self._write("badepoch.obs", "".join(lines))

    def make_nav_unhealthy(self):
        lines = self._lines("nav")
        h = self._header_end(lines)
        for k in range(h, len(lines)):
            if (k - h) % 8 == 6:  # BROADCAST ORBIT - 6: accuracy, health, TGD, IODC
                lines[k] = lines[k][:22] + f"{1.0:19.12E}".replace("E", "D") + lines[k][41:]
        return self._write("unhealthy.nav", "".join(lines))

    def make_base_header_cut(self):
        lines = Path(self["base"]).read_text().splitlines(keepends=True)
        return self._write("base_hdrcut.obs", "".join(lines[:10]))

    # -- trajectories --------------------------------------------------------------------------
    def _estimate_rows(self) -> str:
        """The TST truth as a pgnss solution CSV (what ``pgnss spp`` writes)."""
        from pgnss_graph.evaluation.trajectory_io import read_trajectory
        from pgnss_graph.gnss.time import split_gps_seconds
        from pgnss_graph.io.solution_files import write_solution_csv

        tr = read_trajectory(self["truth"])
        week, tow = split_gps_seconds(tr.t_gps_s)
        p = self.root / "in" / "estimate.csv"
        p.parent.mkdir(exist_ok=True)
        n = len(tr)
        write_solution_csv(p, week, tow, np.array(["fix"] * n), tr.pos_ecef_m, np.full(n, 8),
                           np.full(n, 1.2))
        return p.read_text()

    def make_estimate(self):
        self._estimate_rows()
        return self.root / "in" / "estimate.csv"

    def make_est_truncated(self):  # the last row cut in z: read as a fix 2,000 km off before
        text = self._estimate_rows().rstrip("\n")
        cut = text[: text.rindex("\n") + 1] + ",".join(text[text.rindex("\n") + 1:].split(",")[:6])[:-6]
        return self._write("est_truncated.csv", cut)

    def make_est_short_row(self):
        lines = self._estimate_rows().splitlines(keepends=True)
        lines[40] = ",".join(lines[40].split(",")[:4]) + "\n"
        return self._write("est_short.csv", "".join(lines))

    def make_est_nan(self):
        lines = self._estimate_rows().splitlines(keepends=True)
        f = lines[12].split(",")
        f[3] = "nan"
        lines[12] = ",".join(f)
        return self._write("est_nan.csv", "".join(lines))

    def make_est_no_time_columns(self):
        text = self._estimate_rows().replace("gps_week,tow_s", "week_no,seconds", 1)
        return self._write("est_header.csv", text)

    def make_est_pos_truncated(self):
        from pgnss_graph.evaluation.trajectory_io import read_trajectory
        from pgnss_graph.gnss.time import split_gps_seconds
        from pgnss_graph.io.solution_files import write_pos

        tr = read_trajectory(self["truth"])
        week, tow = split_gps_seconds(tr.t_gps_s)
        n = len(tr)
        p = self.root / "in" / "est_full.pos"
        p.parent.mkdir(exist_ok=True)
        write_pos(p, week, tow, np.array(["fix"] * n), tr.pos_ecef_m, np.full(n, 8), None, ["x"], "single")
        text = p.read_text()
        p.unlink()
        return self._write("est_truncated.pos", text[: len(text) - 60])

    def make_est_other_week(self):
        text = self._estimate_rows()
        return self._write("est_other_week.csv", re.sub(r"^2051,", "2052,", text, flags=re.M))

    def make_tum_short(self):
        return self._write("est.tum", "1.0 1 2 3 0 0 0 1\n2.0 1 2 3 0 0 0\n")

    def _truth_lines(self) -> list[str]:
        return Path(self["truth"]).read_text().splitlines(keepends=True)

    def make_truth_lat95(self):
        lines = self._truth_lines()
        f = lines[100].split(",")
        f[2] = "95.0"
        lines[100] = ",".join(f)
        return self._write("truth_lat95.csv", "".join(lines))

    def make_truth_nan(self):
        lines = self._truth_lines()
        f = lines[7].split(",")
        f[4] = "NaN\n"
        lines[7] = ",".join(f)
        return self._write("truth_nan.csv", "".join(lines))

    def make_truth_high(self):
        lines = self._truth_lines()
        f = lines[20].split(",")
        f[4] = "50006.6\n"
        lines[20] = ",".join(f)
        return self._write("truth_high.csv", "".join(lines))

    def make_truth_truncated(self):
        text = "".join(self._truth_lines()).rstrip("\n")
        return self._write("truth_truncated.csv", text[: text.rindex(",")])

    def make_truth_dup_conflict(self):
        lines = self._truth_lines()
        f = lines[50].split(",")
        f[2] = f"{float(f[2]) + 1e-4:.8f}"  # 11 m north
        lines.insert(51, ",".join(f))
        return self._write("truth_dup_conflict.csv", "".join(lines))

    def make_truth_dup_same(self):
        lines = self._truth_lines()
        lines[60:60] = [lines[59], lines[59]]
        return self._write("truth_dup_same.csv", "".join(lines))

    def make_truth_empty(self):
        return self._write("truth_empty.csv", "\n\n")

    def make_truth_binary(self):
        return self._write("truth_junk.csv", bytes(range(256)) * 4)

    def make_truth_dir(self):
        d = self.root / "in" / "truth_folder.csv"
        d.mkdir(parents=True)
        return d

    # -- configurations ------------------------------------------------------------------------
    def _yaml(self, name: str, text: str) -> Path:
        return self._write(name, text)

    def rinex_config(self, name: str, **over) -> Path:
        ds = {"kind": "rinex", "rover_obs": self["obs"], "nav": [self["nav"]], "systems": "G",
              "truth": "-3976219.5082,3382372.5671,3652512.9849"}
        ds.update(over)
        return self._yaml(name, yaml.safe_dump({"name": "hostile", "methods": ["wls"], "dataset": ds,
                                                "plots": False}))

    def make_cfg_ok(self):
        return self.rinex_config("ok.yaml")

    def make_cfg_trunc_obs(self):
        return self.rinex_config("trunc_obs.yaml", rover_obs=self["obs_header_cut"])

    def make_cfg_bad_truth(self):
        return self.rinex_config("bad_truth.yaml", truth=self["truth_lat95"])

    def make_cfg_binary_nav(self):
        return self.rinex_config("binary_nav.yaml", nav=[self["nav_binary"]])

    def make_cfg_missing_nav(self):
        return self.rinex_config("missing_nav.yaml", nav=[str(self.root / "in" / "gone.nav")])

    def make_cfg_lever(self):
        return self.rinex_config("lever.yaml", lever_arm_m=[1e6, 0, 0])

    def make_cfg_origin(self):
        return self.rinex_config("origin.yaml", enu_origin=[95, 139, 0])

    def make_cfg_truth_point(self):
        return self.rinex_config("truth_point.yaml", truth="95,139,0")

    def make_cfg_dgnss(self):
        p = self.rinex_config("dgnss.yaml")
        p.write_text(p.read_text().replace("- wls", "- dgnss"))
        return p

    def make_cfg_unknown_key(self):
        return self._yaml("unknown_key.yaml", "graph:\n  lag: 5\n")

    def make_cfg_wrong_type(self):
        return self._yaml("wrong_type.yaml", "plots: sometimes\n")

    def make_cfg_bad_method(self):
        return self._yaml("bad_method.yaml", "methods: [wls, magic]\n")

    def make_cfg_elev(self):
        return self._yaml("elev.yaml", "snapshot:\n  elev_mask_deg: 95\n")

    def make_cfg_nan(self):
        return self._yaml("nan.yaml", "snapshot:\n  sigma0_m: .nan\n")

    def make_cfg_empty(self):
        return self._yaml("empty.yaml", "")

    def make_cfg_comments(self):
        return self._yaml("comments.yaml", "# a run configuration\n# (to be written)\n\n")

    def make_cfg_syntax(self):
        return self._yaml("syntax.yaml", "name: x\ndataset:\n  kind: [rinex\nmethods: [wls]\n")

    def make_cfg_tab(self):
        return self._yaml("tab.yaml", "dataset:\n\tkind: rinex\n")

    def make_cfg_list(self):
        return self._yaml("list.yaml", "- wls\n- fgo_batch\n")

    def make_cfg_binary(self):
        return self._write("junk.yaml", b"\xff\xfe\x00binary\x00" * 50)

    def make_cfg_dir(self):
        d = self.root / "in" / "config_folder.yaml"
        d.mkdir(parents=True)
        return d

    def make_cfg_missing(self):
        return self.root / "in" / "no_such_config.yaml"

    def make_sc_unknown_key(self):
        return self._yaml("sc_unknown.yaml", "city:\n  n_blocks_eats: 3\n")

    def make_sc_wrong_type(self):
        return self._yaml("sc_type.yaml", "vehicle:\n  laps: many\n")

    def make_sc_lever(self):
        return self._yaml("sc_lever.yaml", "extrinsics:\n  antenna_lever_arm_m: [0, 0, 1450]\n")

    def make_sc_origin(self):
        return self._yaml("sc_origin.yaml", "origin:\n  lat_deg: 95\n")

    def make_sc_empty(self):
        return self._yaml("sc_empty.yaml", "# nothing\n")

    def make_sc_syntax(self):
        return self._yaml("sc_syntax.yaml", "city:\n  n_blocks_east: 3\n n_blocks_north: 2\n")

    # -- output paths --------------------------------------------------------------------------
    def make_afile(self):
        return self._write("afile", "a file, not a folder\n")

    def make_ro(self):
        """A folder nothing can be written in (for root: /proc, which refuses new files)."""
        if os.geteuid() != 0:
            d = self.root / "readonly"
            d.mkdir()
            d.chmod(0o555)
            return d
        try:
            fd, tmp = tempfile.mkstemp(dir="/proc")
        except OSError:
            return Path("/proc") / "pgnss-hostile"
        os.close(fd)
        os.unlink(tmp)
        pytest.skip("running as root and no folder refuses writes")

    def make_nonempty(self):
        d = self.root / "in" / "mine"
        d.mkdir(parents=True)
        (d / "thesis.tex").write_text("x")
        return d


def _rinex_variants(kind: str) -> dict:
    """make_<kind>_<variant> methods of Files: a RINEX file of that kind damaged one way."""
    def header_cut(self):
        lines = self._lines(kind)
        return self._write(f"hdrcut.{kind}", "".join(lines[: self._header_end(lines) - 3]))

    def version_garbled(self):
        lines = self._lines(kind)
        return self._write(f"garbled.{kind}", "".join(["     X.YZ" + lines[0][9:]] + lines[1:]))

    def version_4(self):
        lines = self._lines(kind)
        return self._write(f"v4.{kind}", "".join(["     4.00" + lines[0][9:]] + lines[1:]))

    def not_rinex(self):
        return self._write(f"hello.{kind}", "hello\nthis is not RINEX\n")

    def empty(self):
        return self._write(f"empty.{kind}", "")

    def blank(self):
        return self._write(f"blank.{kind}", "\n   \n\n")

    def binary(self):
        return self._write(f"junk.{kind}", b"\x1f\x8b\x08\x00" + bytes(range(256)) * 8)

    def directory(self):
        d = self.root / "in" / f"folder.{kind}"
        d.mkdir(parents=True)
        return d

    def missing(self):
        return self.root / "in" / f"missing.{kind}"

    def truncated(self):  # mid-record, mid-line: the documented degradation
        text = Path(self[kind]).read_text()
        return self._write(f"truncated.{kind}", text[: len(text) // 3 + 17])

    return {f"make_{kind}_{f.__name__}": f for f in (header_cut, version_garbled, version_4,
                                                      not_rinex, empty, blank, binary,
                                                      directory, missing, truncated)}


for _kind in ("obs", "nav"):
    for _name, _make in _rinex_variants(_kind).items():
        setattr(Files, _name, _make)


def _resolve(files: Files, args) -> list[str]:
    return [re.sub(r"\{(\w+)\}", lambda m: files[m.group(1)], str(a)) for a in args]


@pytest.fixture
def files(tmp_path, monkeypatch):
    monkeypatch.setenv("PGNSS_CACHE_DIR", str(tmp_path / "cache"))
    f = Files(tmp_path)
    yield f
    ro = tmp_path / "readonly"
    if ro.exists():
        ro.chmod(0o755)


@pytest.fixture
def guards(monkeypatch):
    """A case that gets past validation fails at once instead of simulating or estimating."""
    import pgnss_graph.api as api
    import pgnss_graph.pipeline.run as run
    import pgnss_graph.sim.simulate as sim

    def stop(what):
        def f(*a, **k):
            raise AssertionError(f"{what} started: the bad input was not caught at validation")
        return f

    monkeypatch.setattr(sim, "_simulate_into", stop("a simulation"))
    monkeypatch.setattr(run, "Stages", stop("the run's estimators"))
    monkeypatch.setattr(api, "navigator", stop("the navigator"))
    monkeypatch.setattr(api, "ukf", stop("the UKF"))


def run_in_process(args, cwd: Path, monkeypatch, capsys) -> Result:
    from pgnss_graph.cli import main

    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", ["pgnss", *args])
    capsys.readouterr()
    with pytest.raises(SystemExit) as ei:
        main()
    out, err = capsys.readouterr()
    code = ei.value.code
    return Result(code if isinstance(code, int) else (0 if code is None else 1), out, err)


def run_subprocess(args, cwd: Path) -> Result:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "pgnss_graph", *args], cwd=cwd, capture_output=True,
                       text=True, timeout=120, env=env)
    return Result(r.returncode, r.stdout, r.stderr)


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if "cache" not in p.parts[:len(root.parts) + 1]}


# (id, args, culprit the error line must name); {name} is a hostile input of Files
SPP = "spp"
CASES = [
    # -- RINEX observations ----------------------------------------------------------------------
    ("obs-header-cut", [SPP, "{obs_header_cut}", "{nav}"], "hdrcut.obs: no 'END OF HEADER'"),
    ("obs-version-garbled", [SPP, "{obs_version_garbled}", "{nav}"], "garbled.obs:1: cannot read the RINEX version"),
    ("obs-version-4", [SPP, "{obs_version_4}", "{nav}"], "v4.obs:1: unsupported RINEX version 4.00"),
    ("obs-not-rinex", [SPP, "{obs_not_rinex}", "{nav}"], "hello.obs:1:"),
    ("obs-empty", [SPP, "{obs_empty}", "{nav}"], "empty.obs: file is empty"),
    ("obs-blank", [SPP, "{obs_blank}", "{nav}"], "blank.obs: file is empty"),
    ("obs-binary", [SPP, "{obs_binary}", "{nav}"], "junk.obs: file is binary"),
    ("obs-directory", [SPP, "{obs_directory}", "{nav}"], "folder.obs: is a directory"),
    ("obs-missing", [SPP, "{obs_missing}", "{nav}"], "missing.obs: file not found"),
    ("obs-bad-types", [SPP, "{obs_bad_types}", "{nav}"], "badtypes.obs:12: malformed header line"),
    ("obs-as-nav", [SPP, "{obs}", "{obs}"], "07590920.05o:1: not a navigation file"),
    ("nav-as-obs", [SPP, "{nav}", "{nav}"], "07590920.05n:1: not an observation file"),
    # -- RINEX navigation ------------------------------------------------------------------------
    ("nav-header-cut", [SPP, "{obs}", "{nav_header_cut}"], "hdrcut.nav: no 'END OF HEADER'"),
    ("nav-version-garbled", [SPP, "{obs}", "{nav_version_garbled}"], "garbled.nav:1: cannot read the RINEX version"),
    ("nav-version-4", [SPP, "{obs}", "{nav_version_4}"], "v4.nav:1: unsupported RINEX version 4.00"),
    ("nav-not-rinex", [SPP, "{obs}", "{nav_not_rinex}"], "hello.nav:1:"),
    ("nav-empty", [SPP, "{obs}", "{nav_empty}"], "empty.nav: file is empty"),
    ("nav-binary", [SPP, "{obs}", "{nav_binary}"], "junk.nav: file is binary"),
    ("nav-directory", [SPP, "{obs}", "{nav_directory}"], "folder.nav: is a directory"),
    ("nav-missing", [SPP, "{obs}", "{nav_missing}"], "missing.nav: file not found"),
    ("nav-second-missing", [SPP, "{obs}", "{nav}", "{nav_missing}"], "missing.nav: file not found"),
    ("nav-all-unhealthy", [SPP, "{obs}", "{nav_unhealthy}"], "unhealthy.nav: all 162 ephemerides"),
    ("nav-other-day", [SPP, "{obs}", "{other_day_nav}"], "no observation can be used"),
    ("base-missing", [SPP, "{obs}", "{nav}", "--base", "{obs_missing}"], "missing.obs: file not found"),
    ("base-header-cut", [SPP, "{obs}", "{nav}", "--base", "{base_header_cut}"], "base_hdrcut.obs"),
    # -- spp flags -------------------------------------------------------------------------------
    ("spp-elev-95", [SPP, "{obs}", "{nav}", "--elev-mask", "95"], "--elev-mask"),
    ("spp-elev-negative", [SPP, "{obs}", "{nav}", "--elev-mask", "-10"], "--elev-mask"),
    ("spp-elev-nan", [SPP, "{obs}", "{nav}", "--elev-mask", "nan"], "--elev-mask"),
    ("spp-method", [SPP, "{obs}", "{nav}", "--method", "kalman"], "--method"),
    ("spp-systems", [SPP, "{obs}", "{nav}", "--systems", "X"], "--systems"),
    ("spp-dgnss-no-base", [SPP, "{obs}", "{nav}", "--method", "dgnss"], "needs --base"),
    ("spp-base-pos-short", [SPP, "{obs}", "{nav}", "--base", "{base}", "--base-pos", "1,2"], "--base-pos"),
    ("spp-base-pos-space", [SPP, "{obs}", "{nav}", "--base", "{base}", "--base-pos", "1e7,0,0"], "--base-pos"),
    ("spp-truth-lat95", [SPP, "{obs}", "{nav}", "--truth", "95,139.6,0"], "latitude 95"),
    ("spp-truth-missing", [SPP, "{obs}", "{nav}", "--truth", "{obs_missing}x"], "missing.obsx: file not found"),
    ("spp-truth-truncated", [SPP, "{obs}", "{nav}", "--truth", "{truth_truncated}"], "truth_truncated.csv:485"),
    # -- spp output paths ------------------------------------------------------------------------
    ("spp-out-dot", [SPP, "{obs}", "{nav}", "--out", "."], "--out .: is a folder"),
    ("spp-out-under-file", [SPP, "{obs}", "{nav}", "--out", "{afile}/x.csv"], "--out"),
    ("spp-out-readonly", [SPP, "{obs}", "{nav}", "--out", "{ro}/x.csv"], "--out"),
    ("spp-pos-readonly", [SPP, "{obs}", "{nav}", "--out", "sol.csv", "--pos", "{ro}/x.pos"], "--pos"),
    ("spp-pos-is-out", [SPP, "{obs}", "{nav}", "--out", "sol.csv", "--pos", "sol.csv"], "--pos"),
    # -- eval: estimates and truths --------------------------------------------------------------
    ("eval-est-truncated", ["eval", "{est_truncated}", "{truth}"], "est_truncated.csv:486: row has 6 fields"),
    ("eval-est-short-row", ["eval", "{est_short_row}", "{truth}"], "est_short.csv:41: row has 4 fields"),
    ("eval-est-nan", ["eval", "{est_nan}", "{truth}"], "est_nan.csv:13: position"),
    ("eval-est-no-time", ["eval", "{est_no_time_columns}", "{truth}"], "est_header.csv:1: CSV header"),
    ("eval-est-pos-truncated", ["eval", "{est_pos_truncated}", "{truth}"], "est_truncated.pos:"),
    ("eval-est-tum-short", ["eval", "{tum_short}", "{truth}", "--enu-origin", "22.3,114.17,5"], "est.tum:2: TUM lines"),
    ("eval-est-missing", ["eval", "{obs_missing}.csv", "{truth}"], "missing.obs.csv: file not found"),
    ("eval-est-binary", ["eval", "{truth_binary}", "{truth}"], "truth_junk.csv: file is binary"),
    ("eval-no-common-epoch", ["eval", "{est_other_week}", "{truth}"], "share no epoch"),
    ("eval-truth-lat95", ["eval", "{estimate}", "{truth_lat95}"], "truth_lat95.csv:101: latitude 95"),
    ("eval-truth-nan", ["eval", "{estimate}", "{truth_nan}"], "truth_nan.csv:8: height nan"),
    ("eval-truth-high", ["eval", "{estimate}", "{truth_high}"], "truth_high.csv:21: ground-truth position"),
    ("eval-truth-truncated", ["eval", "{estimate}", "{truth_truncated}"], "truth_truncated.csv:485: row has 4"),
    ("eval-truth-dup-conflict", ["eval", "{estimate}", "{truth_dup_conflict}"], "truth_dup_conflict.csv:52: epoch"),
    ("eval-truth-empty", ["eval", "{estimate}", "{truth_empty}"], "truth_empty.csv: file is empty"),
    ("eval-truth-dir", ["eval", "{estimate}", "{truth_dir}"], "truth_folder.csv: is a directory"),
    ("eval-truth-point-lat", ["eval", "{estimate}", "95,114,5"], "latitude 95"),
    ("eval-truth-point-lon", ["eval", "{estimate}", "22,200,5"], "longitude 200"),
    ("eval-truth-point-height", ["eval", "{estimate}", "22,114,20000"], "height 20000"),
    # -- eval flags and outputs ------------------------------------------------------------------
    ("eval-max-dt-zero", ["eval", "{estimate}", "{truth}", "--max-dt", "0"], "--max-dt"),
    ("eval-max-dt-nan", ["eval", "{estimate}", "{truth}", "--max-dt", "nan"], "--max-dt"),
    ("eval-enu-origin", ["eval", "{tum_short}", "{truth}", "--enu-origin", "95,0,0"], "--enu-origin"),
    ("eval-out-dot", ["eval", "{estimate}", "{truth}", "--out", "."], "--out .: is a folder"),
    ("eval-out-under-file", ["eval", "{estimate}", "{truth}", "--out", "{afile}/e.json"], "--out"),
    ("eval-out-readonly", ["eval", "{estimate}", "{truth}", "--out", "{ro}/e.json"], "--out"),
    # -- simulate --------------------------------------------------------------------------------
    ("sim-unknown-key", ["simulate", "{sc_unknown_key}", "--out", "d"], "city.n_blocks_eats: unknown key"),
    ("sim-wrong-type", ["simulate", "{sc_wrong_type}", "--out", "d"], "vehicle.laps"),
    ("sim-lever-arm", ["simulate", "{sc_lever}", "--out", "d"], "extrinsics.antenna_lever_arm_m"),
    ("sim-origin", ["simulate", "{sc_origin}", "--out", "d"], "origin.lat_deg"),
    ("sim-empty", ["simulate", "{sc_empty}", "--out", "d"], "sc_empty.yaml: the scenario file is empty"),
    ("sim-syntax", ["simulate", "{sc_syntax}", "--out", "d"], "sc_syntax.yaml:3: not valid YAML"),
    ("sim-missing", ["simulate", "{cfg_missing}", "--out", "d"], "no_such_config.yaml"),
    ("sim-directory", ["simulate", "{cfg_dir}", "--out", "d"], "config_folder.yaml: is a directory"),
    ("sim-binary", ["simulate", "{cfg_binary}", "--out", "d"], "junk.yaml: not a text file"),
    ("sim-out-file", ["simulate", "short_test", "--out", "{afile}"], "--out"),
    ("sim-out-nonempty", ["simulate", "short_test", "--out", "."], "not empty"),
    ("sim-out-under-file", ["simulate", "short_test", "--out", "{afile}/d"], "--out"),
    ("sim-out-readonly", ["simulate", "short_test", "--out", "{ro}/d"], "--out"),
    # -- run: configurations ---------------------------------------------------------------------
    ("run-unknown-key", ["run", "{cfg_unknown_key}"], "graph.lag: unknown key"),
    ("run-wrong-type", ["run", "{cfg_wrong_type}"], "wrong_type.yaml: plots"),
    ("run-bad-method", ["run", "{cfg_bad_method}"], "methods.1"),
    ("run-elev-mask", ["run", "{cfg_elev}"], "snapshot.elev_mask_deg"),
    ("run-nan", ["run", "{cfg_nan}"], "snapshot.sigma0_m"),
    ("run-lever-arm", ["run", "{cfg_lever}"], "dataset.lever_arm_m"),
    ("run-enu-origin", ["run", "{cfg_origin}"], "dataset.enu_origin"),
    ("run-truth-point", ["run", "{cfg_truth_point}"], "dataset.truth"),
    ("run-dgnss-no-base", ["run", "{cfg_dgnss}"], "dataset.base_obs"),
    ("run-empty", ["run", "{cfg_empty}"], "empty.yaml: the run configuration is empty"),
    ("run-comments", ["run", "{cfg_comments}"], "comments.yaml: the run configuration is empty"),
    ("run-syntax", ["run", "{cfg_syntax}"], "syntax.yaml:4: not valid YAML"),
    ("run-tab", ["run", "{cfg_tab}"], "tab.yaml:2: not valid YAML"),
    ("run-not-mapping", ["run", "{cfg_list}"], "list.yaml: a run configuration must be a mapping"),
    ("run-binary", ["run", "{cfg_binary}"], "junk.yaml: not a text file"),
    ("run-directory", ["run", "{cfg_dir}"], "config_folder.yaml: is a directory"),
    ("run-missing", ["run", "{cfg_missing}"], "no_such_config.yaml"),
    ("run-missing-nav", ["run", "{cfg_missing_nav}"], "gone.nav"),
    # -- run: the data it names (read before the run folder is made) -----------------------------
    ("run-obs-header-cut", ["run", "{cfg_trunc_obs}", "--out", "r"], "hdrcut.obs: no 'END OF HEADER'"),
    ("run-nav-binary", ["run", "{cfg_binary_nav}", "--out", "r"], "junk.nav: file is binary"),
    ("run-truth-lat95", ["run", "{cfg_bad_truth}", "--out", "r"], "truth_lat95.csv:101: latitude 95"),
    # -- run: output folders ---------------------------------------------------------------------
    ("run-out-file", ["run", "{cfg_ok}", "--out", "{afile}"], "--out"),
    ("run-out-dot", ["run", "{cfg_ok}", "--out", "."], "is not a run folder"),
    ("run-out-nonempty", ["run", "{cfg_ok}", "--out", "{nonempty}"], "is not a run folder"),
    ("run-out-under-file", ["run", "{cfg_ok}", "--out", "{afile}/r"], "--out"),
    ("run-out-readonly", ["run", "{cfg_ok}", "--out", "{ro}/r"], "--out"),
    # -- stream ----------------------------------------------------------------------------------
    ("stream-speed", ["stream", "{cfg_ok}", "--speed", "0"], "--speed"),
    ("stream-speed-inf", ["stream", "{cfg_ok}", "--speed", "inf"], "--speed"),
    ("stream-until", ["stream", "{cfg_ok}", "--until", "-5"], "--until"),
    ("stream-method", ["stream", "{cfg_ok}", "--method", "magic"], "--method"),
    ("stream-empty", ["stream", "{cfg_empty}"], "empty.yaml: the run configuration is empty"),
    ("stream-missing", ["stream", "{cfg_missing}"], "no_such_config.yaml"),
    ("stream-obs-header-cut", ["stream", "{cfg_trunc_obs}", "--out", "s.csv"], "hdrcut.obs"),
    ("stream-out-dot", ["stream", "{cfg_ok}", "--out", "."], "--out .: is a folder"),
    ("stream-out-under-file", ["stream", "{cfg_ok}", "--out", "{afile}/s.csv"], "--out"),
    ("stream-out-readonly", ["stream", "{cfg_ok}", "--out", "{ro}/s.csv"], "--out"),
    # -- calibrate -------------------------------------------------------------------------------
    ("cal-missing", ["calibrate", "{cfg_missing}"], "no_such_config.yaml"),
    ("cal-empty", ["calibrate", "{cfg_empty}"], "empty.yaml: the run configuration is empty"),
    ("cal-unknown-key", ["calibrate", "{cfg_unknown_key}"], "graph.lag: unknown key"),
    ("cal-obs-header-cut", ["calibrate", "{cfg_trunc_obs}", "--run-dir", "rd"], "hdrcut.obs"),
    ("cal-out-dot", ["calibrate", "{cfg_ok}", "--out", "."], "--out .: is a folder"),
    ("cal-out-readonly", ["calibrate", "{cfg_ok}", "--out", "{ro}/c.yaml"], "--out"),
    ("cal-run-dir-file", ["calibrate", "{cfg_ok}", "--run-dir", "{afile}"], "--run-dir"),
]

#: run in a real process too (the console script's own path from exception to exit code); the
#: guards do not reach a subprocess, so none of these may ever get as far as a simulation
SUBPROCESS = {"obs-binary", "nav-all-unhealthy", "eval-est-truncated", "stream-speed", "run-out-file",
              "spp-pos-readonly", "sim-syntax"}


@pytest.mark.parametrize("case_id, args, culprit", CASES, ids=[c[0] for c in CASES])
def test_hostile_input_is_one_error_line(case_id, args, culprit, files, guards, monkeypatch, capsys):
    argv = _resolve(files, args)
    before = _tree(files.root)
    if case_id in SUBPROCESS:
        r = run_subprocess(argv, files.cwd)
    else:
        r = run_in_process(argv, files.cwd, monkeypatch, capsys)
    assert "Traceback" not in r.out + r.err, r.err
    assert r.code == 1, (r.code, r.err)
    assert r.last_err.startswith("error: "), r.err
    assert culprit in r.last_err, r.last_err
    assert len([ln for ln in r.err.splitlines() if ln.startswith("error:")]) == 1, r.err
    assert _tree(files.root) == before, f"left behind: {_tree(files.root) - before}"
    assert (files.cwd / "notes.txt").read_text().startswith("a user's file")


# (id, args, warning, output): exit 0, the documented warning, a complete output
DEGRADED = [
    ("obs-truncated", [SPP, "{obs_truncated}", "{nav}", "--out", "sol.csv"],
     "truncated.obs:", "truncated", "sol.csv"),
    ("nav-truncated", [SPP, "{obs}", "{nav_truncated}", "--out", "sol.csv"],
     "truncated.nav:", "truncated", "sol.csv"),
    ("obs-garbled-epoch", [SPP, "{obs_bad_epoch}", "{nav}", "--out", "sol.csv"],
     "badepoch.obs:18:", "expected an epoch line", "sol.csv"),
    ("truth-repeated-epochs", ["eval", "{estimate}", "{truth_dup_same}", "--out", "e.json"],
     "truth_dup_same.csv:", "2 repeated epoch(s) dropped", "e.json"),
]


@pytest.mark.parametrize("case_id, args, where, warning, output", DEGRADED, ids=[c[0] for c in DEGRADED])
def test_documented_degradation_warns_and_writes_a_complete_output(case_id, args, where, warning, output,
                                                                   files):
    import json

    from pgnss_graph.evaluation.trajectory_io import read_trajectory

    r = run_subprocess(_resolve(files, args), files.cwd)
    assert "Traceback" not in r.out + r.err, r.err
    assert r.code == 0, r.err
    assert any(where in ln and warning in ln for ln in r.err.splitlines() if ln.startswith("WARNING:")), r.err
    out = files.cwd / output
    if out.suffix == ".json":
        stats = json.loads(out.read_text())
        assert stats["n_epochs"] == 485 and stats["h_max_m"] < 1e-3  # counted once, not 487 times
    else:
        tr = read_trajectory(out)
        assert 0 < len(tr) <= 120 and tr.available.any()
    assert not [p for p in files.root.rglob("*") if p.name.endswith(".part")]


@pytest.mark.parametrize("args, culprit", [
    ([SPP, "a.obs", "b.nav", "--elev-mask", "abc"], "'--elev-mask'"),
    ([SPP, "a.obs", "b.nav", "--bogus"], "--bogus"),
    ([SPP], "'obs'"),
    (["frobnicate"], "'frobnicate'"),
    (["eval", "a.csv", "b.csv", "--max-dt", "soon"], "'--max-dt'"),
], ids=["not-a-number", "unknown-option", "missing-argument", "unknown-command", "max-dt-word"])
def test_usage_errors_are_one_line_with_exit_code_2(args, culprit, tmp_path, monkeypatch, capsys):
    r = run_in_process(args, tmp_path, monkeypatch, capsys)
    assert r.code == 2 and "Traceback" not in r.err
    assert r.last_err.startswith("error: ") and culprit in r.last_err, r.err
    assert len(r.err.strip().splitlines()) == 1, r.err


def test_the_case_list_covers_every_command_and_input_kind():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids)) and len(CASES) + len(DEGRADED) >= 60
    commands = {c[1][0] for c in CASES}
    assert commands == {"spp", "eval", "simulate", "run", "stream", "calibrate"}
    for kind in ("obs-", "nav-", "truth-", "est-", "-out-", "empty", "syntax", "unknown-key",
                 "wrong-type", "lever-arm", "binary", "directory", "missing", "truncated", "dup"):
        assert any(kind in i for i in ids), kind
