"""RINEX observation files (2.10, 2.11, 3.00-3.05) -> numpy arrays.

The result is in "long" form: one row per (epoch, satellite) record, one column per observation
code. Codes are normalised to RINEX 3 three-character names (RINEX 2 ``C1`` -> ``C1C``, ``P2`` ->
``C2W``; RINEX 3.02 BeiDou B1 ``C1I`` -> ``C2I``), so that later code sees one naming.

Problems are reported with the file and line. By default a garbled satellite record is dropped
with a warning (logged and kept in ``Observations.warnings``) so one bad line does not lose a
day of data; ``strict=True`` turns every such warning into a :class:`RinexError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import RinexError
from ..time import civil_to_gps
from .common import load_lines, log, normalise_sat, parse_version_line

_NAN = math.nan

# RINEX 2 two-character codes -> RINEX 3 (GPS-centric; attribute W = P(Y) semicodeless).
_V2_CODE_MAP = {
    "C1": "C1C", "P1": "C1W", "L1": "L1C", "D1": "D1C", "S1": "S1C",
    "C2": "C2X", "P2": "C2W", "L2": "L2W", "D2": "D2W", "S2": "S2W",
    "C5": "C5X", "L5": "L5X", "D5": "D5X", "S5": "S5X",
    "C7": "C7X", "L7": "L7X", "D7": "D7X", "S7": "S7X",
    "C8": "C8X", "L8": "L8X", "D8": "D8X", "S8": "S8X",
    "C6": "C6X", "L6": "L6X", "D6": "D6X", "S6": "S6X",
}


@dataclass
class ObsHeader:
    """What the header of an observation file says.

    Attributes
    ----------
    approx_pos_ecef_m : (3,) 'APPROX POSITION XYZ', metres ECEF, or None when absent or zero
    antenna_delta_hen_m : (3,) 'ANTENNA: DELTA H/E/N', metres
    obs_types : per system letter, the list of normalised observation codes in file order
    interval_s : 'INTERVAL' in seconds, or None
    """

    path: Path
    version: float
    system: str
    marker_name: str = ""
    receiver: str = ""
    antenna: str = ""
    approx_pos_ecef_m: np.ndarray | None = None
    antenna_delta_hen_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    obs_types: dict[str, list[str]] = field(default_factory=dict)
    interval_s: float | None = None
    time_system: str = "GPS"
    n_header_lines: int = 0


@dataclass
class Observations:
    """Observations of one receiver.

    Attributes
    ----------
    header : the file header
    epoch_week : (n_epochs,) GPS week of each epoch's receiver time tag
    epoch_tow_s : (n_epochs,) time of week of the receiver time tag, seconds (GPS time scale)
    epoch_flag : (n_epochs,) RINEX epoch flag (0 ok, 1 power failure before this epoch)
    epoch_clock_offset_s : (n_epochs,) receiver clock offset written in the file, NaN if absent
    rec_epoch : (n_records,) index into the epoch arrays of each record
    rec_sat : (n_records,) satellite id, e.g. 'G05', 'C14'
    values : observation code -> (n_records,) value (pseudorange m, phase cycles, Doppler Hz,
        C/N0 dB-Hz); NaN where the record has no such observation
    lli : phase code -> (n_records,) loss-of-lock indicator (0 where blank)
    warnings : problems met while reading (file:line: message)
    """

    header: ObsHeader
    epoch_week: np.ndarray
    epoch_tow_s: np.ndarray
    epoch_flag: np.ndarray
    epoch_clock_offset_s: np.ndarray
    rec_epoch: np.ndarray
    rec_sat: np.ndarray
    values: dict[str, np.ndarray]
    lli: dict[str, np.ndarray]
    warnings: list[str] = field(default_factory=list)

    def epochs(self, start: int, stop: int | None = None) -> "Observations":
        """The epochs ``start:stop`` as observations of their own (what a receiver streams one
        epoch at a time); records keep their order."""
        stop = self.n_epochs if stop is None else stop
        m = (self.rec_epoch >= start) & (self.rec_epoch < stop)
        return Observations(self.header, self.epoch_week[start:stop], self.epoch_tow_s[start:stop],
                            self.epoch_flag[start:stop], self.epoch_clock_offset_s[start:stop],
                            self.rec_epoch[m] - start, self.rec_sat[m], {k: v[m] for k, v in self.values.items()},
                            {k: v[m] for k, v in self.lli.items()}, [])

    @property
    def path(self) -> Path:
        return self.header.path

    @property
    def n_epochs(self) -> int:
        return int(self.epoch_tow_s.size)

    @property
    def n_records(self) -> int:
        return int(self.rec_sat.size)

    @property
    def rec_system(self) -> np.ndarray:
        """(n_records,) system letter of each record."""
        return self.rec_sat.astype("<U1")

    def codes(self) -> list[str]:
        return list(self.values)


class _Reporter:
    """Collects warnings (lenient mode) or raises at the first one (strict mode)."""

    def __init__(self, path: Path, strict: bool, max_logged: int = 10) -> None:
        self.path, self.strict, self.max_logged = path, strict, max_logged
        self.messages: list[str] = []

    def problem(self, line_no: int, message: str) -> None:
        if self.strict:
            raise RinexError(self.path, message, line_no)
        text = f"{self.path}:{line_no}: {message}"
        self.messages.append(text)
        if len(self.messages) <= self.max_logged:
            log.warning(text)
        elif len(self.messages) == self.max_logged + 1:
            log.warning("%s: further problems are not logged one by one (see Observations.warnings)",
                        self.path)


def read_obs(path: str | Path, strict: bool = False) -> Observations:
    """Read a RINEX observation file.

    Parameters
    ----------
    path : RINEX 2.10/2.11 or 3.00-3.05 observation file (plain text; CRLF is fine)
    strict : raise :class:`RinexError` on the first garbled record instead of dropping it

    Raises
    ------
    RinexError
        missing file, unknown version, not an observation file, malformed header, or (strict)
        any garbled or truncated record; always naming the file and line.
    """
    p, lines, ends_cleanly = load_lines(path)
    version, file_type, system = parse_version_line(p, lines[0])
    if file_type != "O":
        raise RinexError(p, f"not an observation file (type {file_type!r} in the version line)", 1)
    hdr = _parse_header(p, lines, version, system)
    if not hdr.obs_types:
        raise RinexError(p, "header declares no observation types "
                            "('SYS / # / OBS TYPES' or '# / TYPES OF OBSERV')", hdr.n_header_lines)
    rep = _Reporter(p, strict)
    if not ends_cleanly and len(lines) > hdr.n_header_lines:
        # The last line has no terminator: the file was cut mid-line, so its fields may be cut too.
        rep.problem(len(lines), "file ends in the middle of a line (truncated?); last line ignored")
        lines = lines[:-1]
    if version >= 3.0:
        body = _parse_body_v3(lines, hdr, rep)
    else:
        body = _parse_body_v2(lines, hdr, rep)
    ep_week, ep_tow, ep_flag, ep_clk, rec_epoch, rec_sat, rec_vals, rec_lli, codes = body
    if len(ep_tow) == 0:
        raise RinexError(p, "no observation epochs could be read")
    vals, llis = rec_vals, rec_lli
    values = {c: vals[:, k].copy() for k, c in enumerate(codes)}
    lli = {c: llis[:, k].copy() for k, c in enumerate(codes) if c[0] == "L"}
    obs = Observations(
        header=hdr,
        epoch_week=np.array(ep_week, dtype=np.int64),
        epoch_tow_s=np.array(ep_tow, dtype=np.float64),
        epoch_flag=np.array(ep_flag, dtype=np.int8),
        epoch_clock_offset_s=np.array(ep_clk, dtype=np.float64),
        rec_epoch=rec_epoch,
        rec_sat=rec_sat,
        values=values,
        lli=lli,
        warnings=rep.messages,
    )
    _check_time_order(obs, rep)
    return obs


def _normalise_code(code: str, system: str, version: float) -> str:
    if version < 3.0:
        return _V2_CODE_MAP.get(code, code if len(code) == 3 else code + "X")
    if system == "C" and version < 3.03 and len(code) == 3 and code[1] == "1":
        # RINEX 3.02 called BeiDou B1 band '1'; 3.03+ calls it '2' ('1' is now B1C).
        return code[0] + "2" + code[2]
    return code


def _parse_header(p: Path, lines: list[str], version: float, system: str) -> ObsHeader:
    hdr = ObsHeader(path=p, version=version, system=system)
    v2_types: list[str] = []
    v2_expected = 0
    pending_sys: str | None = None
    pending_n = 0
    for i, line in enumerate(lines):
        label = line[60:80].strip()
        if label == "END OF HEADER":
            hdr.n_header_lines = i + 1
            break
        try:
            if label == "MARKER NAME":
                hdr.marker_name = line[0:60].strip()
            elif label == "REC # / TYPE / VERS":
                hdr.receiver = line[20:40].strip()
            elif label == "ANT # / TYPE":
                hdr.antenna = line[20:40].strip()
            elif label == "APPROX POSITION XYZ":
                xyz = np.array([float(line[0:14]), float(line[14:28]), float(line[28:42])])
                hdr.approx_pos_ecef_m = xyz if np.linalg.norm(xyz) > 1e6 else None
            elif label == "ANTENNA: DELTA H/E/N":
                hdr.antenna_delta_hen_m = np.array([float(line[0:14]), float(line[14:28]),
                                                    float(line[28:42])])
            elif label == "INTERVAL":
                hdr.interval_s = float(line[0:10]) or None
            elif label == "TIME OF FIRST OBS":
                hdr.time_system = line[48:51].strip() or ("GPS" if system in "GM" else system)
            elif label == "SYS / # / OBS TYPES":
                if line[0] != " ":
                    pending_sys = line[0]
                    pending_n = int(line[3:6])
                    hdr.obs_types[pending_sys] = []
                if pending_sys is None:
                    raise ValueError("continuation line without a system")
                for k in range(13):
                    c = line[7 + 4 * k:10 + 4 * k].strip()
                    if c and len(hdr.obs_types[pending_sys]) < pending_n:
                        hdr.obs_types[pending_sys].append(_normalise_code(c, pending_sys, version))
            elif label == "# / TYPES OF OBSERV":
                if line[0:6].strip():
                    v2_expected = int(line[0:6])
                for k in range(9):
                    c = line[10 + 6 * k:12 + 6 * k].strip()
                    if c and len(v2_types) < v2_expected:
                        v2_types.append(c)
        except (ValueError, IndexError) as exc:
            raise RinexError(p, f"malformed header line '{label}': {exc}", i + 1) from None
    else:
        raise RinexError(p, "no 'END OF HEADER' line")
    if version < 3.0:
        if len(v2_types) != v2_expected:
            raise RinexError(p, f"'# / TYPES OF OBSERV' declares {v2_expected} types but lists "
                                f"{len(v2_types)}", hdr.n_header_lines)
        codes = [_normalise_code(c, "G", version) for c in v2_types]
        # RINEX 2 uses one list for every system in the file.
        for s in "GRECJS":
            hdr.obs_types[s] = codes
        hdr.obs_types["_v2_raw"] = v2_types
    else:
        for s, codes in hdr.obs_types.items():
            if len(codes) == 0:
                raise RinexError(p, f"system {s} declares no observation types", hdr.n_header_lines)
    return hdr


class _Columns:
    """Maps (system, position in that system's type list) to a global column index."""

    def __init__(self, obs_types: dict[str, list[str]]) -> None:
        self.codes: list[str] = []
        self.per_sys: dict[str, list[int]] = {}
        for s, codes in obs_types.items():
            if s.startswith("_"):
                continue
            cols = []
            for c in codes:
                if c not in self.codes:
                    self.codes.append(c)
                cols.append(self.codes.index(c))
            self.per_sys[s] = cols


_DIGIT_WEIGHT_MILLI = np.array([10**12, 10**11, 10**10, 10**9, 10**8, 10**7, 10**6, 10**5, 10**4,
                                10**3, 0, 100, 10, 1], dtype=np.int64)


def _convert_f14_3(chars: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised RINEX F14.3 fields -> values.

    Parameters
    ----------
    chars : (n, 14) uint8 field characters (blank-padded)

    Returns
    -------
    value : (n,) float64 (NaN for blank fields); identical to ``float(text)`` because the
        number is assembled as an exact integer count of thousandths, then divided once
    blank : (n,) field is empty
    bad : (n,) field is garbled (stray characters, misplaced decimal point, embedded blanks)
    """
    space = chars == 32
    blank = space.all(axis=1)
    digit = (chars >= 48) & (chars <= 57)
    minus = chars == 45
    point = chars == 46
    stray = ~(digit | space | minus | point)
    seen = np.cumsum(~space, axis=1) > 0
    inner_space = space & seen
    bad = ~blank & (stray.any(axis=1) | inner_space.any(axis=1) | ~point[:, 10]
                    | (point.sum(axis=1) != 1) | (minus.sum(axis=1) > 1))
    d = np.where(digit, chars.astype(np.int64) - 48, 0)
    milli = d @ _DIGIT_WEIGHT_MILLI
    value = np.where(minus.any(axis=1), -milli, milli) / 1000.0
    value[blank] = np.nan
    return value, blank, bad


def _as_char_matrix(records: list[str], width: int) -> np.ndarray:
    """Blank-pad strings to ``width`` and view them as an (n, width) uint8 matrix."""
    joined = "".join(r.ljust(width)[:width] for r in records)
    return np.frombuffer(joined.encode("latin-1", errors="replace"), dtype=np.uint8).reshape(
        len(records), width)


def _convert_records(records: list[str], starts: list[int], width: int, col_of: list[int],
                     ncol: int, line_of: list[int], sats: list[str], codes: list[str],
                     rep: "_Reporter") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Values (n, ncol) and LLIs of records whose fields start at ``starts`` (one per type).

    Returns the values, the LLI matrix and a keep mask (garbled records dropped with a report).
    """
    n = len(records)
    vals = np.full((n, ncol), np.nan)
    llis = np.zeros((n, ncol), np.int8)
    keep = np.ones(n, bool)
    if n == 0:
        return vals, llis, keep
    m = _as_char_matrix(records, width)
    for k, (a, c) in enumerate(zip(starts, col_of)):
        v, blank, bad = _convert_f14_3(m[:, a:a + 14])
        if np.any(bad):
            for r in np.nonzero(bad & keep)[0]:
                text = bytes(m[r, a:a + 14]).decode("latin-1")
                rep.problem(line_of[r], f"garbled field {codes[k]} of {sats[r]}: {text!r}; "
                                        "record dropped")
            keep &= ~bad
        vals[:, c] = v
        lc = m[:, a + 14]
        llis[:, c] = np.where((lc >= 48) & (lc <= 57), lc - 48, 0)
    return vals, llis, keep


def _parse_body_v3(lines: list[str], hdr: ObsHeader, rep: _Reporter):
    cols = _Columns(hdr.obs_types)
    ncol = len(cols.codes)
    ep_week: list[int] = []
    ep_tow: list[float] = []
    ep_flag: list[int] = []
    ep_clk: list[float] = []
    # Records grouped by system: each system has its own field layout.
    groups: dict[str, tuple[list[str], list[int], list[int], list[str]]] = {
        s: ([], [], [], []) for s in cols.per_sys}
    order_sys: list[str] = []
    order_pos: list[int] = []
    sat_cache: dict[str, str] = {}
    n = len(lines)
    i = hdr.n_header_lines
    per_sys = cols.per_sys
    while i < n:
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        if line[0] != ">":
            rep.problem(i + 1, f"expected an epoch line starting with '>', found {line[:20]!r}; "
                               "skipping to the next epoch")
            i += 1
            while i < n and not lines[i].startswith(">"):
                i += 1
            continue
        flag_txt, nsat_txt = line[31:32].strip(), line[32:35].strip()
        if flag_txt.isdigit() and int(flag_txt) > 1 and nsat_txt.isdigit():
            # Event records (2-5: header lines follow; 6: cycle slips); the date may be blank.
            i += 1 + int(nsat_txt)
            continue
        try:
            year, month, day = int(line[2:6]), int(line[7:9]), int(line[10:12])
            hour, minute, sec = int(line[13:15]), int(line[16:18]), float(line[18:29])
            flag = int(line[31:32] or "0")
            nsat = int(line[32:35])
            clk_txt = line[41:56].strip()
            clk = float(clk_txt) if clk_txt else _NAN
            if not (1 <= month <= 12 and 1 <= day <= 31 and hour < 24 and minute < 60
                    and 0 <= sec < 61 and nsat >= 0):
                raise ValueError("date/time out of range")
        except ValueError as exc:
            rep.problem(i + 1, f"garbled epoch line ({exc}); skipping this epoch")
            i += 1
            while i < n and not lines[i].startswith(">"):
                i += 1
            continue
        week, tow = civil_to_gps(year, month, day, hour, minute, sec)
        e_idx = len(ep_tow)
        ep_week.append(week)
        ep_tow.append(tow)
        ep_flag.append(flag)
        ep_clk.append(clk)
        j = i + 1
        end = i + 1 + nsat
        while j < end:
            if j >= n or lines[j].startswith(">"):
                rep.problem(j + 1 if j < n else n, f"epoch at line {i + 1} announces {nsat} "
                                                   f"satellites but has only {j - i - 1} (truncated)")
                break
            ln = lines[j]
            j += 1
            tok = ln[0:3]
            sat = sat_cache.get(tok)
            if sat is None:
                try:
                    sat = normalise_sat(tok)
                except ValueError as exc:
                    rep.problem(j, f"garbled satellite id ({exc}); record dropped")
                    continue
                sat_cache[tok] = sat
            if sat[0] not in per_sys:
                rep.problem(j, f"satellite {sat} of a system with no 'SYS / # / OBS TYPES'; "
                               "record dropped")
                continue
            g = groups[sat[0]]
            order_sys.append(sat[0])
            order_pos.append(len(g[0]))
            g[0].append(ln)
            g[1].append(e_idx)
            g[2].append(j)
            g[3].append(sat)
        # j is the line after the last record read; a truncated epoch stopped at the next '>'.
        i = j
    # Convert each system's records at once, then put them back in file order.
    parts = {}
    for sys_char, (recs, _eps, line_no, sats) in groups.items():
        codes_k = [cols.codes[c] for c in per_sys[sys_char]]
        starts = [3 + 16 * k for k in range(len(codes_k))]
        width = 3 + 16 * len(codes_k)
        parts[sys_char] = _convert_records(recs, starts, width, per_sys[sys_char], ncol, line_no,
                                           sats, codes_k, rep)
    return _assemble(ep_week, ep_tow, ep_flag, ep_clk, groups, parts, order_sys, order_pos, ncol,
                     cols.codes)


def _assemble(ep_week, ep_tow, ep_flag, ep_clk, groups, parts, order_sys, order_pos, ncol, codes):
    n = len(order_sys)
    vals = np.full((n, ncol), np.nan)
    llis = np.zeros((n, ncol), np.int8)
    keep = np.zeros(n, bool)
    rec_epoch = np.zeros(n, np.int64)
    rec_sat = np.empty(n, dtype="<U3")
    osys = np.array(order_sys, dtype="<U1")
    opos = np.array(order_pos, dtype=np.int64)
    for sys_char, (_recs, eps, _, sats) in groups.items():
        rows = np.nonzero(osys == sys_char)[0]
        if rows.size == 0:
            continue
        v, lli, k = parts[sys_char]
        src = opos[rows]
        vals[rows] = v[src]
        llis[rows] = lli[src]
        keep[rows] = k[src]
        rec_epoch[rows] = np.asarray(eps, np.int64)[src]
        rec_sat[rows] = np.asarray(sats, dtype="<U3")[src]
    return (ep_week, ep_tow, ep_flag, ep_clk, rec_epoch[keep], rec_sat[keep], vals[keep],
            llis[keep], codes)


def _parse_body_v2(lines: list[str], hdr: ObsHeader, rep: _Reporter):
    cols = _Columns(hdr.obs_types)
    codes = hdr.obs_types["G"]
    col_of = [cols.codes.index(c) for c in codes]
    ncol = len(cols.codes)
    ntypes = len(codes)
    lines_per_sat = (ntypes + 4) // 5
    default_sys = hdr.system if hdr.system in "GRECJS" else "G"
    ep_week: list[int] = []
    ep_tow: list[float] = []
    ep_flag: list[int] = []
    ep_clk: list[float] = []
    recs: list[str] = []
    rec_eps: list[int] = []
    rec_lines: list[int] = []
    rec_sats: list[str] = []
    n = len(lines)
    i = hdr.n_header_lines
    while i < n:
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        flag_txt, nsat_txt = line[28:29].strip(), line[29:32].strip()
        if flag_txt.isdigit() and int(flag_txt) > 1 and nsat_txt.isdigit():
            # Event records (2-5: nsat header/comment lines follow; the date may be blank).
            i += 1 + int(nsat_txt)
            continue
        try:
            yy, month, day = int(line[1:3]), int(line[4:6]), int(line[7:9])
            hour, minute, sec = int(line[10:12]), int(line[13:15]), float(line[15:26])
            flag = int(line[28:29] or "0")
            nsat = int(line[29:32])
            if not (1 <= month <= 12 and 1 <= day <= 31 and hour < 24 and minute < 60
                    and 0 <= sec < 61 and nsat >= 0):
                raise ValueError("date/time out of range")
        except ValueError as exc:
            rep.problem(i + 1, f"expected an epoch line, found {line[:32]!r} ({exc}); "
                               "skipping to the next epoch line")
            i += 1
            while i < n and not _looks_like_v2_epoch(lines[i]):
                i += 1
            continue
        clk_txt = line[68:80].strip()
        try:
            clk = float(clk_txt) if clk_txt else _NAN
        except ValueError:
            clk = _NAN
        # Satellite list: 12 per line, continuation lines for more.
        sats_txt = line[32:68]
        n_cont = (nsat - 1) // 12 if nsat > 0 else 0
        for c in range(n_cont):
            if i + 1 + c >= n:
                break
            sats_txt += lines[i + 1 + c][32:68]
        first_data = i + 1 + n_cont
        sats: list[str | None] = []
        for k in range(nsat):
            tok = sats_txt[3 * k:3 * k + 3]
            try:
                sats.append(normalise_sat(tok, default_sys))
            except ValueError:
                rep.problem(i + 1, f"garbled satellite id {tok!r} in epoch line; record dropped")
                sats.append(None)
        year = yy + (2000 if yy < 80 else 1900)
        week, tow = civil_to_gps(year, month, day, hour, minute, sec)
        e_idx = len(ep_tow)
        ep_week.append(week)
        ep_tow.append(tow)
        ep_flag.append(flag)
        ep_clk.append(clk)
        j = first_data
        truncated = False
        for sat in sats:
            if j + lines_per_sat > n:
                rep.problem(n, f"epoch at line {i + 1} is truncated at the end of the file")
                truncated = True
                break
            block = lines[j:j + lines_per_sat]
            start_line = j + 1
            j += lines_per_sat
            if sat is None:
                continue
            recs.append("".join(b.ljust(80)[:80] for b in block))
            rec_eps.append(e_idx)
            rec_lines.append(start_line)
            rec_sats.append(sat)
        i = j
        if truncated:
            break
    starts = [80 * (k // 5) + 16 * (k % 5) for k in range(ntypes)]
    v, lli, keep = _convert_records(recs, starts, 80 * lines_per_sat, col_of, ncol, rec_lines,
                                    rec_sats, codes, rep)
    return (ep_week, ep_tow, ep_flag, ep_clk, np.asarray(rec_eps, np.int64)[keep],
            np.asarray(rec_sats, dtype="<U3")[keep], v[keep], lli[keep], cols.codes)


def _looks_like_v2_epoch(line: str) -> bool:
    try:
        int(line[1:3]), int(line[4:6]), int(line[7:9]), float(line[15:26]), int(line[29:32])
    except ValueError:
        return False
    return line[0] == " " and line[3] == " "


def _check_time_order(obs: Observations, rep: _Reporter) -> None:
    t = (obs.epoch_week - obs.epoch_week[0]) * 604800.0 + obs.epoch_tow_s
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        raise RinexError(obs.path, f"epochs are not in increasing time order "
                                   f"({bad.size} step(s) back or repeated, first after epoch "
                                   f"{bad[0] + 1})")
