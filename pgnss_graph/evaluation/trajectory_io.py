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
import re
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..frames import EnuFrame, geodetic_to_ecef
from ..gnss.constants import SECONDS_PER_WEEK
from ..gnss.time import civil_to_gps
from ..trajectory import Trajectory


def static_point(text: str, source: str = "") -> Trajectory:
    """A fixed point from 'lat,lon,h' (degrees, metres) or 'x,y,z' (ECEF metres)."""
    parts = [p for p in re.split(r"[,\s]+", text.strip()) if p]
    try:
        vals = np.array([float(p) for p in parts[:3]])
    except ValueError:
        raise InputFileError(source or text, f"cannot read a static point from {text!r}") from None
    if vals.size != 3:
        raise InputFileError(source or text, f"a static point needs 3 numbers, got {text!r}")
    if np.linalg.norm(vals) > 1e6:
        xyz = vals
    elif abs(vals[0]) <= 90 and abs(vals[1]) <= 360:
        xyz = geodetic_to_ecef(np.deg2rad(vals[0]), np.deg2rad(vals[1]), vals[2])
    else:
        raise InputFileError(source or text, f"{text!r} is neither lat,lon,h nor ECEF x,y,z")
    return Trajectory(np.zeros(0), xyz.reshape(1, 3), np.ones(1, bool), static=True,
                      source=source or "static point")


def read_trajectory(spec: str | Path, enu_origin_ecef_m: np.ndarray | None = None) -> Trajectory:
    """Read a trajectory or ground truth from a file, or a static point from a string.

    Parameters
    ----------
    spec : path, or 'lat,lon,h' / 'x,y,z'
    enu_origin_ecef_m : (3,) origin of the ENU frame TUM positions are expressed in; when None,
        TUM positions are taken as ECEF if they are far from the origin (|p| > 6e6 m)
    """
    p = Path(spec)
    if not p.exists():
        if re.fullmatch(r"\s*[-+0-9.eE]+\s*[, ]\s*[-+0-9.eE]+\s*[, ]\s*[-+0-9.eE]+\s*", str(spec)):
            return static_point(str(spec))
        raise InputFileError(p, "file not found")
    text = p.read_text(errors="replace")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        raise InputFileError(p, "file is empty")
    first = lines[0].strip()
    if p.suffix.lower() == ".pos" or first.startswith("%"):
        return _read_pos(p, text)
    if p.suffix.lower() == ".tum":
        return _read_tum(p, lines, enu_origin_ecef_m)
    if len(lines) == 1 and len(re.split(r"[,\s]+", first)) == 3:
        return static_point(first, str(p))
    return _read_csv(p, text, enu_origin_ecef_m)


def _read_csv(p: Path, text: str, enu_origin: np.ndarray | None) -> Trajectory:
    rows = list(csv.reader(text.splitlines()))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    header = [c.strip().lower() for c in rows[0]]
    has_header = not _is_number(header[0])
    body = rows[1:] if has_header else rows
    if not body:
        raise InputFileError(p, "no data rows")
    if not has_header:
        header = ["gpsweek", "tow", "lat", "lon", "height"] if len(rows[0]) == 5 else []
        if not header:
            raise InputFileError(p, "CSV without a header must have 5 columns "
                                    "(GPS week, TOW, lat deg, lon deg, height m)", 1)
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
    if iw is None or it is None:
        raise InputFileError(p, f"CSV header {rows[0]} has no GPS week / time-of-week columns "
                                "(expected e.g. gps_week,tow_s or GPSweek,TOW)", 1)
    n = len(body)
    t = np.full(n, np.nan)
    xyz = np.full((n, 3), np.nan)
    avail = np.zeros(n, bool)
    first_line = 2 if has_header else 1
    for r, row in enumerate(body):
        ln = first_line + r
        try:
            t[r] = float(row[iw]) * SECONDS_PER_WEEK + float(row[it])
            if ist is not None and row[ist].strip().lower() == "unavailable":
                continue
            if ix is not None and iy is not None and iz is not None and row[ix].strip():
                xyz[r] = [float(row[ix]), float(row[iy]), float(row[iz])]
            elif ilat is not None and ilon is not None and ih is not None and row[ilat].strip():
                xyz[r] = geodetic_to_ecef(np.deg2rad(float(row[ilat])), np.deg2rad(float(row[ilon])),
                                          float(row[ih]))
            else:
                continue
        except (ValueError, IndexError):
            raise InputFileError(p, f"cannot read row {row!r}", ln) from None
        avail[r] = np.all(np.isfinite(xyz[r]))
    if not np.all(np.isfinite(t)):
        raise InputFileError(p, "rows without a time")
    return Trajectory(t, xyz, avail, source=str(p))


def _read_pos(p: Path, text: str) -> Trajectory:
    ts, xyz, avail, q = [], [], [], []
    llh = None
    for ln_no, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("%"):
            if "GPST" in s and ("x-ecef" in s or "latitude" in s):
                llh = "latitude" in s
            continue
        parts = s.split()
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
        pos = geodetic_to_ecef(np.deg2rad(a), np.deg2rad(b), c) if llh else np.array([a, b, c])
        ts.append(w * SECONDS_PER_WEEK + tow)
        xyz.append(pos)
        avail.append(True)
        q.append(quality)
    if not ts:
        raise InputFileError(p, "no solution lines")
    return Trajectory(np.array(ts), np.array(xyz), np.array(avail), source=str(p),
                      extra={"quality": np.array(q)})


def _read_tum(p: Path, lines: list[str], enu_origin: np.ndarray | None) -> Trajectory:
    data = []
    for ln_no, line in enumerate(lines, start=1):
        if line.lstrip().startswith("#"):
            continue
        try:
            vals = [float(v) for v in line.split()]
        except ValueError:
            raise InputFileError(p, f"cannot read TUM line {line[:60]!r}", ln_no) from None
        if len(vals) != 8:
            raise InputFileError(p, f"TUM lines have 8 numbers (t x y z qx qy qz qw), got {len(vals)}",
                                 ln_no)
        data.append(vals)
    if not data:
        raise InputFileError(p, "no TUM poses")
    arr = np.array(data)
    xyz = arr[:, 1:4]
    if enu_origin is not None:
        xyz = EnuFrame.at(enu_origin).to_ecef(xyz)
    elif np.median(np.linalg.norm(xyz, axis=1)) < 6.0e6:
        raise InputFileError(p, "TUM positions look local (ENU); give the ENU origin "
                                "(--enu-origin lat,lon,h) to compare them with ECEF truth")
    return Trajectory(arr[:, 0], xyz, np.ones(len(arr), bool), source=str(p),
                      extra={"quat_xyzw": arr[:, 4:8]})


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
