"""Writing RINEX 2.11 observation files from RINEX 3 ones, as another receiver would record them.

Written from the RINEX 2.11 text layout only (independently of the readers under test): GPS
records keep their C1C/L1C/D1C/S1C values as C1/L1/D1/S1, other constellations are dropped, and
a few GLONASS records (R) are added, as a GPS + GLONASS receiver writes them. ``keep`` picks
the epochs to write (irregular spacing); ``jitter_s`` shifts each written tag by a receiver
clock offset, the pseudoranges and phases moving with it, as a real receiver's float tags
(``x.3999998``) do.
"""

from __future__ import annotations

from datetime import datetime, timedelta
from pathlib import Path

import numpy as np

C_M_S = 299792458.0
F_L1_HZ = 1575.42e6


def _epochs(lines: list[str]) -> tuple[list[str], list[tuple[datetime, dict[str, list[str]]]]]:
    i = next(j for j, ln in enumerate(lines) if "END OF HEADER" in ln) + 1
    header, out = lines[:i], []
    while i < len(lines):
        f = lines[i][1:].split()
        t = datetime(int(f[0]), int(f[1]), int(f[2]), int(f[3]), int(f[4])) + timedelta(seconds=float(f[5]))
        n = int(f[7])
        recs = {ln[:3]: ln[3:].rstrip("\n") for ln in lines[i + 1:i + 1 + n]}
        out.append((t, recs))
        i += 1 + n
    return header, out


def _value(rec: str, j: int) -> float | None:
    s = rec[16 * j:16 * j + 14]
    return float(s) if s.strip() else None


def write_rinex2(src: Path, dst: Path, keep: np.ndarray | None = None, jitter_s: np.ndarray | None = None,
                 interval_s: float | None = None, version: str = "2.11", glonass: bool = True) -> int:
    """Convert ``src`` (RINEX 3, G with C1C L1C D1C S1C first) to RINEX 2.11 ``dst``.

    keep : indices of the epochs to write (default all);  jitter_s : per written epoch, tag shift (s)
    interval_s : written as INTERVAL (None: no INTERVAL line);  returns the epochs written.
    """
    header, epochs = _epochs(Path(src).read_text().splitlines(keepends=True))
    keep = np.arange(len(epochs)) if keep is None else np.asarray(keep)
    jitter = np.zeros(keep.size) if jitter_s is None else np.asarray(jitter_s, float)
    approx = next(ln for ln in header if "APPROX POSITION XYZ" in ln)
    t0 = epochs[keep[0]][0]

    def h(text: str, label: str) -> str:
        return f"{text:<60.60s}{label:<20.20s}\n"

    kind = "M (MIXED)" if glonass else "G (GPS)"
    out = [h(f"{version:>9s}           OBSERVATION DATA    {kind}", "RINEX VERSION / TYPE"),
           h("tests.gnss.rinex2   pgnss_graph tests   20260101 000000 UTC", "PGM / RUN BY / DATE"),
           h("ROVER", "MARKER NAME"), h("pgnss_graph         tests", "OBSERVER / AGENCY"),
           h("0                   TEST-RX             1.0", "REC # / TYPE / VERS"),
           h("0                   TEST-ANT", "ANT # / TYPE"), approx,
           h("        0.0000        0.0000        0.0000", "ANTENNA: DELTA H/E/N"),
           h("     1     1", "WAVELENGTH FACT L1/2"),
           h("     4    C1    L1    D1    S1", "# / TYPES OF OBSERV")]
    if interval_s is not None:
        out.append(h(f"{interval_s:10.3f}", "INTERVAL"))
    out.append(h(f"{t0.year:6d}{t0.month:6d}{t0.day:6d}{t0.hour:6d}{t0.minute:6d}"
                 f"{t0.second + t0.microsecond * 1e-6 + float(jitter[0]):13.7f}     GPS", "TIME OF FIRST OBS"))
    out.append(h("", "END OF HEADER"))
    for n_written, (k, dt) in enumerate(zip(keep, jitter)):
        t, recs = epochs[k]
        sats = sorted(s for s in recs if s[0] == "G")
        rows = {s: recs[s] for s in sats}
        if glonass and len(sats) >= 2:  # two GLONASS satellites seen by the receiver too
            for r, g in zip(("R05", "R14"), sats[:2]):
                rows[r] = recs[g]
        names = list(rows)
        sec = t.second + t.microsecond * 1e-6 + float(dt)  # timedelta would round dt to 1 us
        line = (f" {t.year % 100:02d} {t.month:2d} {t.day:2d} {t.hour:2d} {t.minute:2d}{sec:11.7f}"
                f"  0{len(names):3d}")
        for j, s in enumerate(names):
            if j and j % 12 == 0:
                out.append(line + "\n")
                line = " " * 32
            line += s
        out.append(line + "\n")
        for s in names:
            rec = rows[s]
            fields = []
            for j in range(4):
                v = _value(rec, j)
                if v is None:
                    fields.append(" " * 16)
                    continue
                shift = 1000.0 if s[0] == "R" else 0.0
                if j == 0:
                    v += C_M_S * dt + shift
                elif j == 1:
                    v += F_L1_HZ * dt + shift / (C_M_S / F_L1_HZ)
                flags = rec[16 * j + 14:16 * j + 16]
                fields.append(f"{v:14.3f}{flags}")
            out.append("".join(fields).rstrip() + "\n")
        del n_written
    Path(dst).write_text("".join(out))
    return int(keep.size)
