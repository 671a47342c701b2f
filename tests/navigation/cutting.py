"""Cutting a data set's files at a time T, as if the recording had stopped there.

RINEX 3 observations keep the epochs stamped at or before T; RINEX 3 navigation keeps the
messages transmitted at or before T (a receiver has no message before it is broadcast); a
ROS2 bag keeps the messages stamped at or before T. The city model has no time: it is copied.
Written with the RINEX text layout and rosbags only, independently of the readers under test.
"""

from __future__ import annotations

import shutil
from datetime import datetime, timezone
from pathlib import Path

GPS_EPOCH = datetime(1980, 1, 6, tzinfo=timezone.utc)


def _gps_s(y, mo, d, h, mi, s) -> float:
    t = datetime(int(y), int(mo), int(d), int(h), int(mi), tzinfo=timezone.utc)
    return (t - GPS_EPOCH).total_seconds() + float(s)


def cut_rinex_obs(src: Path, dst: Path, t_cut_s: float) -> int:
    """Copy the header and the epochs with t <= ``t_cut_s`` (GPS s); returns the epochs kept."""
    return keep_rinex_obs_epochs(src, dst, lambda t: t <= t_cut_s + 1e-6)[0]


def cut_rinex_nav(src: Path, dst: Path, t_cut_s: float) -> tuple[int, int]:
    """Copy the header and the GPS/BeiDou/Galileo/QZSS messages transmitted at or before
    ``t_cut_s`` (the first field of the record's 7th broadcast-orbit line, seconds of the week of
    the record's clock epoch; BeiDou in BDT = GPS - 14 s). Returns (kept, dropped)."""
    lines = Path(src).read_text().splitlines(keepends=True)
    i = next(j for j, ln in enumerate(lines) if "END OF HEADER" in ln) + 1
    out = lines[:i]
    kept = dropped = 0
    while i < len(lines):
        rec = [lines[i]]
        i += 1
        while i < len(lines) and lines[i][:1] == " ":
            rec.append(lines[i])
            i += 1
        head = rec[0]
        toc = _gps_s(*head[4:23].split())
        if head[0] == "C":
            toc += 14.0
        tx = toc
        if len(rec) >= 8:
            sow = float(rec[7][4:23].replace("D", "E"))
            week_start = toc - (toc % 604800.0)
            tx = week_start + sow + (14.0 if head[0] == "C" else 0.0)
            if tx - toc > 302400:
                tx -= 604800.0
            elif toc - tx > 302400:
                tx += 604800.0
        if tx <= t_cut_s + 1e-6:
            out += rec
            kept += 1
        else:
            dropped += 1
    Path(dst).write_text("".join(out))
    return kept, dropped


def cut_bag(src: Path, dst: Path, t_cut_s: float) -> int:
    """Copy a ROS2 bag's messages stamped at or before ``t_cut_s`` (GPS s); returns the count."""
    from rosbags.rosbag2 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore

    leap, gps_unix = 18, 315_964_800
    t_ns = int(round((t_cut_s + gps_unix - leap) * 1e9))
    ts = get_typestore(Stores.ROS2_HUMBLE)
    n = 0
    with Reader(src) as r:
        w = Writer(dst, version=9)
        w.open()
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ts) for c in r.connections}
        for c, stamp, raw in r.messages():
            if stamp <= t_ns:
                w.write(conns[c.id], stamp, raw)
                n += 1
        w.close()
    return n


def copy(src: Path, dst: Path) -> None:
    shutil.copyfile(src, dst)


def keep_rinex_obs_epochs(src: Path, dst: Path, keep) -> tuple[int, int]:
    """Copy the header and the epochs whose GPS time t satisfies ``keep(t)`` (an outage, a
    slice of a long file); returns (kept, dropped)."""
    lines = Path(src).read_text().splitlines(keepends=True)
    out, kept, dropped, on = [], 0, 0, True
    in_header = True
    for ln in lines:
        if in_header:
            out.append(ln)
            in_header = "END OF HEADER" not in ln
            continue
        if ln.startswith(">"):
            on = bool(keep(_gps_s(*ln[1:].split()[:6])))
            kept += on
            dropped += not on
        if on:
            out.append(ln)
    Path(dst).write_text("".join(out))
    return kept, dropped
