"""Helpers shared by the RINEX readers: file loading, version line, number fields."""

from __future__ import annotations

import logging
from pathlib import Path

from ...errors import RinexError

log = logging.getLogger("pgnss_graph.rinex")

#: 2.00-2.09 are read as RINEX 2 (IGS broadcast files carry "     2" or "2.00"; RTKLIB reads them)
SUPPORTED_VERSIONS = (2.00, 2.01, 2.02, 2.03, 2.04, 2.05, 2.06, 2.07, 2.08, 2.09, 2.10, 2.11,
                      3.00, 3.01, 3.02, 3.03, 3.04, 3.05)


def load_lines(path: str | Path) -> tuple[Path, list[str], bool]:
    """Read a text file as lines (CR, LF or CRLF endings).

    Returns the path, the lines without line terminators, and whether the file ended with a
    line terminator (a file that does not may have been truncated mid-line).
    """
    p = Path(path)
    if not p.exists():
        raise RinexError(p, "file not found")
    if p.is_dir():
        raise RinexError(p, "is a directory, expected a RINEX file")
    raw = p.read_bytes()
    if not raw.strip():
        raise RinexError(p, "file is empty")
    if b"\x00" in raw[:4096]:
        raise RinexError(p, "file is binary (compressed? Hatanaka/gzip files must be decompressed first)")
    text = raw.decode("ascii", errors="replace")
    ends_cleanly = text.endswith("\n") or text.endswith("\r")
    return p, text.splitlines(), ends_cleanly


def parse_version_line(path: Path, line: str) -> tuple[float, str, str]:
    """Parse 'RINEX VERSION / TYPE'. Returns (version, file_type, system_char)."""
    if "RINEX VERSION" not in line[60:]:
        raise RinexError(path, "first line is not a 'RINEX VERSION / TYPE' header line", 1)
    try:
        version = float(line[0:9])
    except ValueError:
        raise RinexError(path, f"cannot read the RINEX version from {line[0:9]!r}", 1) from None
    version = round(version, 2)
    if not any(abs(version - v) < 1e-6 for v in SUPPORTED_VERSIONS):
        raise RinexError(path, f"unsupported RINEX version {version:.2f} (supported: 2.00-2.11, "
                               "3.00-3.05)", 1)
    file_type = line[20:21].upper()
    system = line[40:41].upper() or "G"
    return version, file_type, system


def parse_float_d(s: str) -> float:
    """Parse a Fortran D/E-exponent number; blank is 0.0 (as RINEX specifies)."""
    s = s.strip()
    if not s:
        return 0.0
    return float(s.replace("D", "E").replace("d", "e"))


def normalise_sat(token: str, default_system: str = "G") -> str:
    """'G 2', 'G02', ' 2', '2' -> 'G02'. Raises ValueError on garbage."""
    t = token.strip()
    if not t:
        raise ValueError("empty satellite id")
    if t[0].isdigit():
        sys_char, num = default_system, t
    else:
        sys_char, num = t[0].upper(), t[1:].strip()
    prn = int(num)
    if not 0 < prn < 100 or sys_char not in "GRECJSI":
        raise ValueError(f"bad satellite id {token!r}")
    return f"{sys_char}{prn:02d}"
