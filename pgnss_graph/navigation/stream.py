"""Estimates as they are produced, one CSV line per epoch, flushed: ``pgnss stream``.

The columns are the solution CSV's (DESIGN section 12) followed by what a live consumer wants:
which output the line is (``zero_delay`` at once, ``smoothed`` when the state leaves the window),
the antenna's horizontal standard deviation, the epoch's latency, and the NLOS decisions
(signals corrected, excluded, dropped as model-blocked). Paced at real time on request.
"""

from __future__ import annotations

import time
from typing import IO, Iterable

import numpy as np

from ..frames import ecef_to_geodetic
from ..gnss.time import split_gps_seconds
from ..io.solution_files import CSV_COLUMNS
from .events import Event, GnssEvent
from .navigator import NavEstimate

STREAM_COLUMNS = CSV_COLUMNS + ("output", "sigma_h_m", "latency_ms", "n_corrected", "n_excluded")


def estimate_line(e: NavEstimate) -> str:
    """One CSV line (no newline) of an estimate."""
    w, tow = split_gps_seconds(e.t_s)
    out = "smoothed" if e.smoothed else "zero_delay"
    dec = e.decisions
    n_c = int(np.sum(dec.action == "corrected")) if dec is not None else 0
    n_x = int(np.sum(np.isin(dec.action, ("excluded", "model_blocked")))) if dec is not None else 0
    lat = f"{1e3 * e.latency_s:.1f}" if np.isfinite(e.latency_s) else ""
    if e.status == "unavailable" or not np.isfinite(e.antenna_ecef_m).all():
        return f"{int(w)},{float(tow):.4f},unavailable,,,,,,,0,,{out},,{lat},{n_c},{n_x}"
    x = e.antenna_ecef_m
    la, lo, h = ecef_to_geodetic(x.reshape(1, 3))
    c = e.cov_antenna_enu_m2
    sig = f"{np.sqrt(max(0.5 * (c[0, 0] + c[1, 1]), 0.0)):.3f}" if c is not None and np.isfinite(c).all() else ""
    return (f"{int(w)},{float(tow):.4f},{e.status},{x[0]:.4f},{x[1]:.4f},{x[2]:.4f},{np.rad2deg(la[0]):.9f},"
            f"{np.rad2deg(lo[0]):.9f},{h[0]:.4f},{e.n_sat},,{out},{sig},{lat},{n_c},{n_x}")


def stream(nav, events: Iterable[Event], out: IO[str], realtime: bool = False, smoothed: bool = False,
           speed: float = 1.0) -> int:
    """Push ``events`` through ``nav`` and write each estimate to ``out`` as it is produced.

    ``realtime``: wait so that the data's clock advances with the wall clock (``speed`` times as
    fast); ``smoothed``: also write the lag-smoothed estimates as states leave the window.
    Returns the number of lines written (header excluded).
    """
    out.write(",".join(STREAM_COLUMNS) + "\n")
    out.flush()
    n = 0
    t_wall0 = t_data0 = None
    for ev in events:
        if realtime:
            if t_data0 is None:
                t_wall0, t_data0 = time.monotonic(), ev.t_s
            wait = (ev.t_s - t_data0) / speed - (time.monotonic() - t_wall0)
            if wait > 0:
                time.sleep(wait)
        res = nav.push(ev)
        if not isinstance(ev, GnssEvent):
            continue
        for e in res:
            if e.smoothed and not smoothed:
                continue
            out.write(estimate_line(e) + "\n")
            n += 1
        out.flush()
    if smoothed and hasattr(nav, "finish"):
        for e in nav.finish():
            out.write(estimate_line(e) + "\n")
            n += 1
        out.flush()
    return n


__all__ = ["stream", "estimate_line", "STREAM_COLUMNS"]
