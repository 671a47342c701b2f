"""Reading trajectories and ground truth in the formats users have.

Supported (detected from the content, not only the extension):

- pgnss solution CSV (``gps_week,tow_s,status,x_m,y_m,z_m,...``, DESIGN section 12)
- pgnss ``truth.csv`` (``gps_week,tow_s,x_m,y_m,z_m,...``)
- UrbanNav / GraphGNSSLib ground truth CSV (``GPSweek,TOW,lat,lon,height``, with or without header)
- Kaggle-style ``Week,TOW_s,Latitude_deg,Longitude_deg,Height_m``
- RTKLIB ``.pos`` (ECEF or LLH columns, GPST as week/tow or calendar)
- TUM (``t x y z qx qy qz qw``; t in GPS seconds, x y z in ENU of a given origin, or ECEF)
- a static point: the string ``"lat,lon,h"`` (degrees, metres) or ``"x,y,z"`` (ECEF), or a file
  holding one such line (``base_position.txt``)

All readers return a :class:`Trajectory` of antenna ECEF positions with GPS times. Every problem
raises :class:`InputFileError` naming the file and line.
"""

from __future__ import annotations

import csv
import logging
import re
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..frames import HEIGHT_RANGE_M, EnuFrame, ecef_to_geodetic, geodetic_problem, geodetic_to_ecef
from ..gnss.constants import SECONDS_PER_WEEK
from ..gnss.time import civil_to_gps
from ..trajectory import Trajectory

log = logging.getLogger("pgnss_graph.evaluation")

#: two rows of one epoch farther apart than this are contradictory, not a repeated line
DUPLICATE_TOLERANCE_M = 1.0


def static_point(text: str, source: str = "") -> Trajectory:
    """A fixed point from 'lat,lon,h' (degrees, metres) or 'x,y,z' (ECEF metres).

    The point must be on the ground: latitude within +-90, longitude +-180, height (also of an
    ECEF point) within ``HEIGHT_RANGE_M``.
    """
    where = source or text
    parts = [p for p in re.split(r"[,\s]+", text.strip()) if p]
    try:
        vals = np.array([float(p) for p in parts[:3]])
    except ValueError:
        raise InputFileError(where, f"cannot read a static point from {text!r}") from None
    if vals.size != 3 or len(parts) != 3:
        raise InputFileError(where, f"a static point needs 3 numbers, got {text!r}")
    if not np.all(np.isfinite(vals)):
        raise InputFileError(where, f"static point {text!r} is not finite")
    if np.linalg.norm(vals) > 1e6:
        xyz = vals
        h = float(ecef_to_geodetic(xyz)[2])
        lo, hi = HEIGHT_RANGE_M
        if not lo <= h <= hi:
            raise InputFileError(where, f"ECEF point {text!r} is {h:.0f} m from the ellipsoid "
                                        f"(outside {lo:g}..{hi:g} m)")
    else:
        why = geodetic_problem(*vals)
        if why:
            raise InputFileError(where, f"{text!r} as lat,lon,h: {why}")
        xyz = geodetic_to_ecef(np.deg2rad(vals[0]), np.deg2rad(vals[1]), vals[2])
    return Trajectory(np.zeros(0), xyz.reshape(1, 3), np.ones(1, bool), static=True,
                      source=source or "static point")


def read_trajectory(spec: str | Path, enu_origin_ecef_m: np.ndarray | None = None,
                    truth: bool = False) -> Trajectory:
    """Read a trajectory or ground truth from a file, or a static point from a string.

    Parameters
    ----------
    spec : path, or 'lat,lon,h' / 'x,y,z'
    enu_origin_ecef_m : (3,) origin of the ENU frame TUM positions are expressed in; when None,
        TUM positions are taken as ECEF if they are far from the origin (|p| > 6e6 m)
    truth : a ground truth: every position must also be on the ground (height within
        ``HEIGHT_RANGE_M``); an estimate may be any distance off

    Every row must be complete (a truncated last line is an error naming the file and line),
    finite and, in latitude/longitude, within +-90 / +-180 degrees. Rows repeating an epoch are
    dropped with a warning when they agree within ``DUPLICATE_TOLERANCE_M``, else an error.
    """
    p = Path(spec)
    if not p.exists():
        if re.fullmatch(r"\s*[-+0-9.eE]+\s*[, ]\s*[-+0-9.eE]+\s*[, ]\s*[-+0-9.eE]+\s*", str(spec)):
            return static_point(str(spec))
        raise InputFileError(p, "file not found")
    if p.is_dir():
        raise InputFileError(p, "is a directory, expected a trajectory file")
    raw = p.read_bytes()
    if b"\x00" in raw[:4096]:
        raise InputFileError(p, "file is binary, expected a text trajectory (CSV, .pos, TUM)")
    text = raw.decode("utf-8", errors="replace")
    numbered = [(i, ln) for i, ln in enumerate(text.splitlines(), start=1) if ln.strip()]
    if not numbered:
        raise InputFileError(p, "file is empty")
    first = numbered[0][1].strip()
    if p.suffix.lower() == ".pos" or first.startswith("%"):
        rows = _read_pos(p, numbered)
    elif p.suffix.lower() == ".tum":
        rows = _read_tum(p, numbered, enu_origin_ecef_m)
    elif len(numbered) == 1 and len(re.split(r"[,\s]+", first)) == 3:
        return static_point(first, str(p))
    else:
        rows = _read_csv(p, numbered)
    return _finish(p, *rows, truth=truth)


def _finish(p: Path, t: np.ndarray, xyz: np.ndarray, avail: np.ndarray, line_no: np.ndarray,
            extra: dict[str, np.ndarray], truth: bool) -> Trajectory:
    """The checks every format shares, then the Trajectory."""
    bad = ~np.isfinite(t)
    if np.any(bad):
        raise InputFileError(p, "time is not finite", int(line_no[np.argmax(bad)]))
    if truth and np.any(avail):
        h = ecef_to_geodetic(xyz[avail])[2]
        lo, hi = HEIGHT_RANGE_M
        off = ~((h >= lo) & (h <= hi))
        if np.any(off):
            k = int(np.argmax(off))
            raise InputFileError(p, f"ground-truth position is {h[k]:.0f} m from the ellipsoid "
                                    f"(outside {lo:g}..{hi:g} m)", int(line_no[avail][k]))
    keep = _drop_duplicates(p, t, xyz, avail, line_no)
    if keep is not None:
        t, xyz, avail = t[keep], xyz[keep], avail[keep]
        extra = {k: v[keep] for k, v in extra.items()}
    return Trajectory(t, xyz, avail, source=str(p), extra=extra)


def _drop_duplicates(p: Path, t, xyz, avail, line_no) -> np.ndarray | None:
    """Rows to keep when some epochs repeat (None: none do); contradictory repeats raise."""
    order = np.argsort(t, kind="stable")
    ts = t[order]
    rep = np.nonzero(ts[1:] == ts[:-1])[0] + 1  # sorted positions repeating the one before
    if rep.size == 0:
        return None
    keep = np.ones(t.size, bool)
    for k in rep:
        i, j = order[k - 1], order[k]
        while not keep[i]:  # compare with the first row of that epoch
            k -= 1
            i = order[k - 1]
        same = avail[i] == avail[j] and (
            not avail[i] or np.linalg.norm(xyz[i] - xyz[j]) <= DUPLICATE_TOLERANCE_M)
        if not same:
            what = (f"{np.linalg.norm(xyz[i] - xyz[j]):.1f} m apart" if avail[i] and avail[j]
                    else "one with a position, one without")
            raise InputFileError(p, f"epoch {t[j]:.3f} s repeats line {int(line_no[i])} with a "
                                    f"different position ({what})", int(line_no[j]))
        keep[j] = False
    log.warning("%s: %d repeated epoch(s) dropped (same time and position as an earlier line, "
                "first at line %d)", p, int((~keep).sum()), int(line_no[~keep][0]))
    return keep


def _geodetic_row(p: Path, ln: int, lat: float, lon: float, h: float) -> np.ndarray:
    why = geodetic_problem(lat, lon)
    if why or not np.isfinite(h):
        raise InputFileError(p, why or f"height {h:g} is not finite", ln)
    return geodetic_to_ecef(np.deg2rad(lat), np.deg2rad(lon), h)


def _finite_row(p: Path, ln: int, vals: list[float]) -> np.ndarray:
    v = np.array(vals, float)
    if not np.all(np.isfinite(v)):
        raise InputFileError(p, f"position {vals} is not finite", ln)
    return v


def _read_csv(p: Path, numbered: list[tuple[int, str]]):
    rows = csv.reader([s for _, s in numbered])  # one row per line (no quoted line breaks)
    parsed = [(ln, r) for (ln, _), r in zip(numbered, rows) if r and any(c.strip() for c in r)]
    if not parsed:
        raise InputFileError(p, "file is empty")
    head_ln, head = parsed[0]
    header = [c.strip().lower() for c in head]
    has_header = not _is_number(header[0])
    body = parsed[1:] if has_header else parsed
    if not body:
        raise InputFileError(p, "no data rows")
    if not has_header:
        header = ["gpsweek", "tow", "lat", "lon", "height"] if len(head) == 5 else []
        if not header:
            raise InputFileError(p, "CSV without a header must have 5 columns "
                                    "(GPS week, TOW, lat deg, lon deg, height m)", head_ln)
    col = {name: i for i, name in enumerate(header)}

    def pick(*names: str) -> int | None:
        for n in names:
            if n in col:
                return col[n]
        return None

    iw = pick("gps_week", "gpsweek", "week")
    it = pick("tow_s", "tow", "gps_tow", "time_of_week")
    ix, iy, iz = pick("x_m", "x_ecef_m", "x"), pick("y_m", "y_ecef_m", "y"), pick("z_m", "z_ecef_m", "z")
    ilat = pick("lat_deg", "latitude_deg", "lat", "latitude")
    ilon = pick("lon_deg", "longitude_deg", "lon", "longitude")
    ih = pick("height_m", "height", "h", "alt", "altitude_m")
    ist = pick("status")
    iout = pick("output")
    if iw is None or it is None:
        raise InputFileError(p, f"CSV header {head} has no GPS week / time-of-week columns "
                                "(expected e.g. gps_week,tow_s or GPSweek,TOW)", head_ln)
    if iout is not None and len({r[iout].strip() for _, r in body if len(r) > iout}) > 1:
        raise InputFileError(p, "holds both zero_delay and smoothed rows (pgnss stream --smoothed): "
                                "keep one kind, e.g. grep -v smoothed")
    n = len(body)
    t = np.full(n, np.nan)
    xyz = np.full((n, 3), np.nan)
    avail = np.zeros(n, bool)
    lines = np.array([ln for ln, _ in body], int)
    for r, (ln, row) in enumerate(body):
        if len(row) < len(header) or any(c.strip() for c in row[len(header):]):
            raise InputFileError(p, f"row has {len(row)} fields, the header {len(header)} "
                                    "(truncated or garbled line)", ln)
        try:
            t[r] = float(row[iw]) * SECONDS_PER_WEEK + float(row[it])
            if ist is not None and row[ist].strip().lower() == "unavailable":
                continue
            if ix is not None and iy is not None and iz is not None and row[ix].strip():
                xyz[r] = _finite_row(p, ln, [float(row[ix]), float(row[iy]), float(row[iz])])
            elif ilat is not None and ilon is not None and ih is not None and row[ilat].strip():
                xyz[r] = _geodetic_row(p, ln, float(row[ilat]), float(row[ilon]), float(row[ih]))
            else:
                continue
        except ValueError:
            raise InputFileError(p, f"cannot read row {row!r}", ln) from None
        avail[r] = True
    return t, xyz, avail, lines, {}


def _read_pos(p: Path, numbered: list[tuple[int, str]]):
    ts, xyz, q, lines = [], [], [], []
    llh = None
    n_fields = None
    for ln_no, line in numbered:
        s = line.strip()
        if s.startswith("%"):
            if "GPST" in s and ("x-ecef" in s or "latitude" in s):
                llh = "latitude" in s
            continue
        parts = [x for x in re.split(r"[,\s]+", s) if x]  # RTKLIB writes ' ' or ',' separators
        if n_fields is None:
            n_fields = len(parts)
        elif len(parts) != n_fields:
            raise InputFileError(p, f"solution line has {len(parts)} fields, the first one "
                                    f"{n_fields} (truncated or garbled line)", ln_no)
        try:
            if "/" in parts[0]:
                y, mo, d = (int(v) for v in parts[0].split("/"))
                hh, mm, ss = parts[1].split(":")
                w, tow = civil_to_gps(y, mo, d, int(hh), int(mm), float(ss))
                rest = parts[2:]
            else:
                w, tow = int(parts[0]), float(parts[1])
                rest = parts[2:]
            a, b, c = float(rest[0]), float(rest[1]), float(rest[2])
            quality = int(rest[3]) if len(rest) > 3 else 5
        except (ValueError, IndexError):
            raise InputFileError(p, f"cannot read solution line {s[:60]!r}", ln_no) from None
        if llh is None:
            llh = abs(a) <= 90 and abs(b) <= 360
        pos = _geodetic_row(p, ln_no, a, b, c) if llh else _finite_row(p, ln_no, [a, b, c])
        ts.append(w * SECONDS_PER_WEEK + tow)
        xyz.append(pos)
        q.append(quality)
        lines.append(ln_no)
    if not ts:
        raise InputFileError(p, "no solution lines")
    return (np.array(ts), np.array(xyz), np.ones(len(ts), bool), np.array(lines, int),
            {"quality": np.array(q)})


def _read_tum(p: Path, numbered: list[tuple[int, str]], enu_origin: np.ndarray | None):
    data, lines = [], []
    for ln_no, line in numbered:
        if line.lstrip().startswith("#"):
            continue
        try:
            vals = [float(v) for v in line.split()]
        except ValueError:
            raise InputFileError(p, f"cannot read TUM line {line[:60]!r}", ln_no) from None
        if len(vals) != 8:
            raise InputFileError(p, f"TUM lines have 8 numbers (t x y z qx qy qz qw), got {len(vals)}",
                                 ln_no)
        _finite_row(p, ln_no, vals[1:4])
        data.append(vals)
        lines.append(ln_no)
    if not data:
        raise InputFileError(p, "no TUM poses")
    arr = np.array(data)
    xyz = arr[:, 1:4]
    if enu_origin is not None:
        xyz = EnuFrame.at(enu_origin).to_ecef(xyz)
    elif np.median(np.linalg.norm(xyz, axis=1)) < 6.0e6:
        raise InputFileError(p, "TUM positions look local (ENU); give the ENU origin "
                                "(--enu-origin lat,lon,h) to compare them with ECEF truth")
    return arr[:, 0], xyz, np.ones(len(arr), bool), np.array(lines, int), {"quat_xyzw": arr[:, 4:8]}


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
