"""RINEX navigation files (2.10/2.11 GPS, 3.0x mixed or per-system) -> broadcast ephemerides.

Keplerian records (GPS, Galileo, BeiDou, QZSS) become columns of :class:`KeplerEphemerides`, with
every epoch converted to GPS time (BeiDou's BDT week/seconds are shifted by 1356 weeks and 14 s).
GLONASS and SBAS records are recognised and counted but not used yet. Several files merge into one
set; duplicates (same satellite, toe and issue of data) are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import RinexError
from ..constants import BDT_MINUS_GPST_S, BDT_WEEK_OFFSET, SECONDS_PER_WEEK
from ..time import civil_to_gps, time_diff_s
from .common import load_lines, log, normalise_sat, parse_float_d, parse_version_line

# Orbit-line layout shared by GPS, Galileo, BeiDou and QZSS (RINEX 3 tables A6, A8, A14, A10).
_ORBIT_FIELDS = (
    ("iode", "crs", "delta_n", "m0"),
    ("cuc", "e", "cus", "sqrt_a"),
    ("toe_sow", "cic", "omega0", "cis"),
    ("i0", "crc", "omega", "omega_dot"),
    ("idot", "l2_codes", "week", "l2p_flag"),
    ("accuracy_m", "health", "tgd1_s", "tgd2_s"),
    ("t_trans_sow", "fit_h", "spare1", "spare2"),
)
_FIELDS = ("af0", "af1", "af2") + tuple(f for row in _ORBIT_FIELDS for f in row)
_LINES_PER_RECORD = {"G": 8, "E": 8, "C": 8, "J": 8, "I": 8, "R": 4, "S": 4}


@dataclass
class KeplerEphemerides:
    """Broadcast Keplerian ephemerides, one entry per record (columns are numpy arrays).

    Times: ``toc_week``/``toc_tow_s`` and ``toe_week``/``toe_tow_s`` are in GPS time;
    ``toe_sow`` is the toe as broadcast, in the satellite system's own seconds of week (BDT for
    BeiDou), needed by the orbit formulas. Angles in radians, rates rad/s, clock terms s, s/s,
    s/s^2, group delays s (``tgd1_s``: GPS TGD, Galileo BGD E5a/E1, BeiDou TGD1 B1/B3;
    ``tgd2_s``: Galileo BGD E5b/E1, BeiDou TGD2 B2/B3).
    """

    sat: np.ndarray
    cols: dict[str, np.ndarray]
    toc_week: np.ndarray
    toc_tow_s: np.ndarray
    toe_week: np.ndarray
    toe_tow_s: np.ndarray

    def __len__(self) -> int:
        return int(self.sat.size)

    def __getattr__(self, name: str) -> np.ndarray:
        cols = self.__dict__.get("cols")
        if cols is not None and name in cols:
            return cols[name]
        raise AttributeError(name)

    @property
    def system(self) -> np.ndarray:
        return self.sat.astype("<U1")

    @property
    def prn_num(self) -> np.ndarray:
        """(n,) PRN numbers as integers."""
        return self.cols["prn"].astype(np.int64)

    def subset(self, mask: np.ndarray) -> "KeplerEphemerides":
        return KeplerEphemerides(self.sat[mask], {k: v[mask] for k, v in self.cols.items()},
                                 self.toc_week[mask], self.toc_tow_s[mask],
                                 self.toe_week[mask], self.toe_tow_s[mask])


@dataclass
class NavData:
    """Merged navigation data from one or more files.

    Attributes
    ----------
    eph : Keplerian ephemerides of G/E/C/J satellites
    iono : Klobuchar parameters by key 'GPS' or 'BDS': (alpha (4,), beta (4,)); absent if not in
        any header
    n_glonass : number of GLONASS records seen (not used for positioning yet)
    paths : files merged
    """

    eph: KeplerEphemerides
    iono: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    leap_seconds: int | None = None
    n_glonass: int = 0
    paths: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def time_span(self) -> tuple[float, float] | None:
        """(first, last) toe in continuous GPS seconds, or None when empty."""
        if len(self.eph) == 0:
            return None
        t = self.eph.toe_week * SECONDS_PER_WEEK + self.eph.toe_tow_s
        return float(t.min()), float(t.max())


def read_nav(path: str | Path, strict: bool = False) -> NavData:
    """Read one RINEX navigation file. See :func:`read_navs`."""
    return read_navs([path], strict=strict)


def read_navs(paths: list[str | Path] | tuple[str | Path, ...], strict: bool = False) -> NavData:
    """Read and merge RINEX navigation files.

    Parameters
    ----------
    paths : RINEX 2 GPS nav (.n), RINEX 3 mixed or per-system nav (.rnx, .nav, .19n, .19b ...)
    strict : raise on the first garbled record instead of dropping it with a warning

    Raises
    ------
    RinexError
        missing file, unknown version, not a navigation file, or (strict) a garbled record.
    """
    sats: list[str] = []
    rows: list[list[float]] = []
    tocs: list[tuple[int, float]] = []
    iono: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    leap: int | None = None
    n_glo = 0
    warnings: list[str] = []
    plist = [Path(p) for p in paths]
    if not plist:
        raise RinexError(Path("."), "no navigation file given")
    for p in plist:
        s, r, t, io, lp, ng, w = _read_one(p, strict)
        sats += s
        rows += r
        tocs += t
        for k, v in io.items():
            iono.setdefault(k, v)
        leap = leap if leap is not None else lp
        n_glo += ng
        warnings += w
    eph = _build(sats, rows, tocs)
    return NavData(eph=eph, iono=iono, leap_seconds=leap, n_glonass=n_glo, paths=plist,
                   warnings=warnings)


def _read_one(p: Path, strict: bool):
    _, lines, ends_cleanly = load_lines(p)
    version, file_type, system = parse_version_line(p, lines[0])
    if version >= 3.0:
        if file_type != "N":
            raise RinexError(p, f"not a navigation file (type {file_type!r} in the version line)", 1)
        default_sys = system if system != "M" else "G"
    else:
        types = {"N": "G", "G": "R", "H": "S", "E": "E", "C": "C", "L": "E"}
        if file_type not in types:
            raise RinexError(p, f"not a navigation file (type {file_type!r} in the version line)", 1)
        default_sys = types[file_type]
        if system.strip() and file_type not in "NG":
            default_sys = system
    iono: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    alpha: dict[str, np.ndarray] = {}
    beta: dict[str, np.ndarray] = {}
    leap = None
    n_header = 0
    for i, line in enumerate(lines):
        label = line[60:80].strip()
        try:
            if label == "END OF HEADER":
                n_header = i + 1
                break
            if label == "IONOSPHERIC CORR":
                key = line[0:4].strip()
                vals = np.array([parse_float_d(line[5 + 12 * k:17 + 12 * k]) for k in range(4)])
                if key in ("GPSA", "BDSA", "QZSA"):
                    alpha[key[:3]] = vals
                elif key in ("GPSB", "BDSB", "QZSB"):
                    beta[key[:3]] = vals
            elif label == "ION ALPHA":
                alpha["GPS"] = np.array([parse_float_d(line[2 + 12 * k:14 + 12 * k]) for k in range(4)])
            elif label == "ION BETA":
                beta["GPS"] = np.array([parse_float_d(line[2 + 12 * k:14 + 12 * k]) for k in range(4)])
            elif label == "LEAP SECONDS":
                leap = int(line[0:6])
        except ValueError as exc:
            raise RinexError(p, f"malformed header line '{label}': {exc}", i + 1) from None
    else:
        raise RinexError(p, "no 'END OF HEADER' line")
    for k in alpha:
        if k in beta:
            iono[k] = (alpha[k], beta[k])

    sats: list[str] = []
    rows: list[list[float]] = []
    tocs: list[tuple[int, float]] = []
    warnings: list[str] = []
    n_glo = 0

    def problem(line_no: int, msg: str) -> None:
        if strict:
            raise RinexError(p, msg, line_no)
        text = f"{p}:{line_no}: {msg}"
        warnings.append(text)
        if len(warnings) <= 10:
            log.warning(text)

    if not ends_cleanly:
        problem(len(lines), "file ends in the middle of a line (truncated?); last record may be lost")
    n = len(lines)
    i = n_header
    v3 = version >= 3.0
    off = 4 if v3 else 3  # column of the first value on orbit lines
    while i < n:
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        try:
            if v3:
                sat = normalise_sat(line[0:3], default_sys)
            else:
                sat = normalise_sat(line[0:2], default_sys)
        except ValueError:
            problem(i + 1, f"expected the first line of a navigation record, found {line[:24]!r}; "
                           "skipping")
            i += 1
            continue
        sys_char = sat[0]
        nlines = _LINES_PER_RECORD.get(sys_char, 8)
        if v3 and sys_char in "RS":
            # RINEX 3.05 added a fourth orbit line for GLONASS: count continuation lines instead.
            j = i + 1
            while j < n and lines[j][:1] == " " and j - i < 5:
                j += 1
            nlines = j - i
        if i + nlines > n:
            problem(i + 1, f"navigation record of {sat} is truncated at the end of the file")
            break
        block = lines[i:i + nlines]
        start = i + 1
        i += nlines
        if sys_char in "RS":
            n_glo += sys_char == "R"
            continue
        if sys_char == "I":
            continue
        try:
            ep = block[0]
            if v3:
                year, month, day = int(ep[4:8]), int(ep[9:11]), int(ep[12:14])
                hour, minute, sec = int(ep[15:17]), int(ep[18:20]), float(ep[21:23])
                first = 23
            else:
                yy = int(ep[3:5])
                year = yy + (2000 if yy < 80 else 1900)
                month, day = int(ep[6:8]), int(ep[9:11])
                hour, minute, sec = int(ep[12:14]), int(ep[15:17]), float(ep[17:22])
                first = 22
            if not (1 <= month <= 12 and 1 <= day <= 31 and hour < 24 and minute < 60):
                raise ValueError("date/time out of range")
            vals = [parse_float_d(ep[first + 19 * k:first + 19 * (k + 1)]) for k in range(3)]
            for r in range(7):
                ln = block[1 + r]
                if r < 6 and not ln[off:off + 19].strip():
                    raise ValueError(f"orbit line {r + 1} is empty")
                vals += [parse_float_d(ln[off + 19 * k:off + 19 * (k + 1)]) for k in range(4)]
        except (ValueError, IndexError) as exc:
            problem(start, f"garbled navigation record of {sat} ({exc}); record dropped")
            continue
        if not all(np.isfinite(vals)):
            problem(start, f"non-finite value in navigation record of {sat}; record dropped")
            continue
        week, tow = civil_to_gps(year, month, day, hour, minute, sec)
        sats.append(sat)
        rows.append(vals)
        tocs.append((week, tow))
    return sats, rows, tocs, iono, leap, n_glo, warnings


def _build(sats: list[str], rows: list[list[float]], tocs: list[tuple[int, float]]) -> KeplerEphemerides:
    if not rows:
        empty = np.zeros(0)
        return KeplerEphemerides(np.zeros(0, "<U3"), {f: empty for f in _FIELDS + ("prn",)},
                                 np.zeros(0, np.int64), empty, np.zeros(0, np.int64), empty)
    sat = np.array(sats, dtype="<U3")
    m = np.array(rows, dtype=np.float64)
    cols = {f: m[:, k].copy() for k, f in enumerate(_FIELDS)}
    cols["prn"] = np.array([int(s[1:]) for s in sats], dtype=np.float64)
    toc_week = np.array([t[0] for t in tocs], dtype=np.int64)
    toc_tow = np.array([t[1] for t in tocs], dtype=np.float64)
    system = sat.astype("<U1")
    is_bds = system == "C"
    # BeiDou epochs are BDT: toc calendar -> shift by +14 s; toe from the BDT week/sow.
    toc_tow = toc_tow - np.where(is_bds, BDT_MINUS_GPST_S, 0.0)
    week_field = cols["week"].astype(np.int64)
    toe_week = np.where(is_bds, week_field + BDT_WEEK_OFFSET, week_field)
    toe_tow = cols["toe_sow"] - np.where(is_bds, BDT_MINUS_GPST_S, 0.0)
    # Normalise tows into [0, 1 week).
    for w, t in ((toc_week, toc_tow), (toe_week, toe_tow)):
        carry = np.floor(t / SECONDS_PER_WEEK).astype(np.int64)
        w += carry
        t -= carry * SECONDS_PER_WEEK
    # The week field may be modulo 1024 or stale; trust toc's week and keep toe within half a
    # week of toc (RTKLIB's adjweek).
    d = time_diff_s(toe_week, toe_tow, toc_week, toc_tow)
    toe_week = toe_week - np.round(d / SECONDS_PER_WEEK).astype(np.int64)
    # Drop exact duplicates (the same broadcast seen in several files).
    key = np.rec.fromarrays([sat, toe_week, np.round(toe_tow, 3), cols["iode"], cols["af0"]])
    _, first = np.unique(key, return_index=True)
    first.sort()
    eph = KeplerEphemerides(sat, cols, toc_week, toc_tow, toe_week, toe_tow)
    if first.size != sat.size:
        keep = np.zeros(sat.size, bool)
        keep[first] = True
        eph = eph.subset(keep)
    return eph
