"""RINEX 3.04 writers (observation and mixed navigation), used by the simulator.

The output follows the RINEX 3.04 specification closely enough for RTKLIB, georinex and this
package's readers: fixed-width header labels in columns 61-80, ``>`` epoch records, F14.3
observations with loss-of-lock and signal-strength digits, D19.12-style navigation fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from ..constants import BDT_MINUS_GPST_S, BDT_WEEK_OFFSET
from ..time import gps_to_civil, normalise
from .nav import _ORBIT_FIELDS


def _hline(text: str, label: str) -> str:
    return f"{text:<60.60s}{label:<20.20s}\n"


def _d19(v: float) -> str:
    return f"{v:19.12E}"


@dataclass
class ObsHeaderInfo:
    marker_name: str
    approx_pos_ecef_m: np.ndarray
    obs_types: dict[str, list[str]]
    interval_s: float
    receiver: str = "PGNSS-SIM"
    antenna: str = "PGNSS-SIM-ANT"
    antenna_delta_hen_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    comments: list[str] = field(default_factory=list)


def write_obs(path: str | Path, info: ObsHeaderInfo, epoch_week: np.ndarray, epoch_tow_s: np.ndarray,
              rec_epoch: np.ndarray, rec_sat: np.ndarray, values: dict[str, np.ndarray],
              lli: dict[str, np.ndarray] | None = None, ssi: np.ndarray | None = None) -> Path:
    """Write a RINEX 3.04 observation file.

    Parameters
    ----------
    epoch_week, epoch_tow_s : (n_epochs,) receiver time tags (GPS time scale)
    rec_epoch, rec_sat : (n_records,) epoch index and satellite id of each record (sorted by epoch)
    values : code -> (n_records,) values (NaN: not observed); codes per system in ``info.obs_types``
    lli : phase code -> (n_records,) loss-of-lock indicators
    ssi : (n_records,) signal strength indicator 1-9 (0 or missing: blank)
    """
    lli = lli or {}
    with open(path, "w", newline="\n") as f:
        _obs_header(f, info, epoch_week, epoch_tow_s)
        starts = np.flatnonzero(np.r_[True, rec_epoch[1:] != rec_epoch[:-1]]) if rec_epoch.size else []
        bounds = list(starts) + [rec_epoch.size]
        by_epoch = {int(rec_epoch[a]): (a, b) for a, b in zip(bounds[:-1], bounds[1:])}
        for e in range(epoch_tow_s.size):
            a, b = by_epoch.get(e, (0, 0))
            y, mo, d, hh, mi, ss = gps_to_civil(int(epoch_week[e]), float(epoch_tow_s[e]))
            f.write(f"> {y:04d} {mo:02d} {d:02d} {hh:02d} {mi:02d}{ss:11.7f}  0{b - a:3d}\n")
            for r in range(a, b):
                sat = str(rec_sat[r])
                parts = [sat]
                for code in info.obs_types[sat[0]]:
                    v = values[code][r]
                    if not np.isfinite(v):
                        parts.append(" " * 16)
                        continue
                    flag = lli.get(code)
                    lchar = str(int(flag[r])) if flag is not None and flag[r] else " "
                    schar = str(int(ssi[r])) if ssi is not None and 0 < ssi[r] <= 9 else " "
                    parts.append(f"{v:14.3f}{lchar}{schar}")
                f.write("".join(parts).rstrip() + "\n")
    return Path(path)


def _obs_header(f: TextIO, info: ObsHeaderInfo, week: np.ndarray, tow: np.ndarray) -> None:
    f.write(_hline("     3.04           OBSERVATION DATA    M: MIXED", "RINEX VERSION / TYPE"))
    f.write(_hline(f"{'pgnss_graph sim':<20s}{'pgnss_graph':<20s}{'20260101 000000 UTC':<20s}",
                   "PGM / RUN BY / DATE"))
    for c in info.comments:
        f.write(_hline(c, "COMMENT"))
    f.write(_hline(info.marker_name, "MARKER NAME"))
    f.write(_hline(f"{'GEODETIC':<20s}", "MARKER TYPE"))
    f.write(_hline(f"{'pgnss_graph':<20s}{'pgnss_graph':<40s}", "OBSERVER / AGENCY"))
    f.write(_hline(f"{'0':<20s}{info.receiver:<20s}{'1.0':<20s}", "REC # / TYPE / VERS"))
    f.write(_hline(f"{'0':<20s}{info.antenna:<20s}", "ANT # / TYPE"))
    x, y, z = info.approx_pos_ecef_m
    f.write(_hline(f"{x:14.4f}{y:14.4f}{z:14.4f}", "APPROX POSITION XYZ"))
    h, e, n = info.antenna_delta_hen_m
    f.write(_hline(f"{h:14.4f}{e:14.4f}{n:14.4f}", "ANTENNA: DELTA H/E/N"))
    for sys_char, codes in info.obs_types.items():
        for k in range(0, len(codes), 13):
            chunk = " ".join(codes[k:k + 13])
            head = f"{sys_char}  {len(codes):3d} " if k == 0 else "      "
            f.write(_hline(f"{head}{chunk}", "SYS / # / OBS TYPES"))
    f.write(_hline(f"{info.interval_s:10.3f}", "INTERVAL"))
    for label, i in (("TIME OF FIRST OBS", 0), ("TIME OF LAST OBS", -1)):
        y, mo, d, hh, mi, ss = gps_to_civil(int(week[i]), float(tow[i]))
        f.write(_hline(f"{y:6d}{mo:6d}{d:6d}{hh:6d}{mi:6d}{ss:13.7f}     GPS", label))
    f.write(_hline("", "END OF HEADER"))


def write_nav(path: str | Path, sat: np.ndarray, toc_week: np.ndarray, toc_tow_s: np.ndarray,
              cols: dict[str, np.ndarray], iono: dict[str, tuple[np.ndarray, np.ndarray]],
              leap_seconds: int = 18) -> Path:
    """Write a RINEX 3.04 mixed navigation file of Keplerian records (GPS, Galileo, BeiDou).

    ``toc_week``/``toc_tow_s`` are GPS time; ``cols`` hold the broadcast fields in the system's
    own conventions (BeiDou: ``toe_sow`` and ``week`` in BDT), keyed as in
    :data:`pgnss_graph.gnss.rinex.nav._ORBIT_FIELDS` plus ``af0``, ``af1``, ``af2``.
    """
    with open(path, "w", newline="\n") as f:
        f.write(_hline("     3.04           N: GNSS NAV DATA    M: MIXED", "RINEX VERSION / TYPE"))
        f.write(_hline(f"{'pgnss_graph sim':<20s}{'pgnss_graph':<20s}{'20260101 000000 UTC':<20s}",
                       "PGM / RUN BY / DATE"))
        for key, (alpha, beta) in iono.items():
            for tag, vals in ((f"{key}A", alpha), (f"{key}B", beta)):
                f.write(_hline(f"{tag:<4s} " + "".join(f"{v:12.4E}" for v in vals), "IONOSPHERIC CORR"))
        f.write(_hline(f"{leap_seconds:6d}", "LEAP SECONDS"))
        f.write(_hline("", "END OF HEADER"))
        order = np.lexsort((toc_tow_s, toc_week, sat))
        for i in order:
            s = str(sat[i])
            w, t = int(toc_week[i]), float(toc_tow_s[i])
            if s[0] == "C":  # epochs of BeiDou records are BDT
                w, t = normalise(w, t + BDT_MINUS_GPST_S)
                w, t = int(w), float(t)
            y, mo, d, hh, mi, ss = gps_to_civil(w, t)
            f.write(f"{s} {y:04d} {mo:02d} {d:02d} {hh:02d} {mi:02d} {int(round(ss)):02d}"
                    f"{_d19(cols['af0'][i])}{_d19(cols['af1'][i])}{_d19(cols['af2'][i])}\n")
            for row in _ORBIT_FIELDS:
                vals = [cols[k][i] for k in row]
                if row[0] == "t_trans_sow":
                    vals = vals[:2]  # the last line of a GPS/BeiDou record has two fields
                f.write("    " + "".join(_d19(v) for v in vals) + "\n")
    return Path(path)


def bdt_week_sow(gps_week: int, gps_tow_s: float) -> tuple[int, float]:
    """GPS week/tow -> BeiDou week (BDT) and seconds of BDT week."""
    w, t = normalise(gps_week, gps_tow_s + BDT_MINUS_GPST_S)
    return int(w) - BDT_WEEK_OFFSET, float(t)
