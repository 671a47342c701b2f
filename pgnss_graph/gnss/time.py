"""GNSS time: calendar <-> GPS week/time-of-week, time systems.

Internally a time is GPS week (int) plus time of week in seconds (float), so that a time of week
keeps sub-nanosecond resolution. ``gps_seconds`` (float seconds since 1980-01-06) is used only at
interfaces and for coarse bookkeeping. BeiDou time is GPST - 14 s; Galileo time equals GPST for
positioning purposes (the GGTO is nanoseconds).
"""

from __future__ import annotations

import numpy as np

from .constants import SECONDS_PER_WEEK

_GPS_EPOCH_DAYS = 723_125  # _days_from_civil(1980, 1, 6): start of GPS week 0


def _days_from_civil(year: int, month: int, day: int) -> int:
    """Days since 0000-03-01 in the proleptic Gregorian calendar (Howard Hinnant's algorithm)."""
    y = year - (month <= 2)
    era = y // 400
    yoe = y - era * 400
    mp = (month + 9) % 12
    doy = (153 * mp + 2) // 5 + day - 1
    doe = yoe * 365 + yoe // 4 - yoe // 100 + doy
    return era * 146_097 + doe


def civil_to_gps(year: int, month: int, day: int, hour: int, minute: int,
                 second: float) -> tuple[int, float]:
    """Calendar time in a GPS-like time scale (no leap seconds) -> (week, tow_s)."""
    days = _days_from_civil(year, month, day) - _GPS_EPOCH_DAYS
    week, dow = divmod(days, 7)
    tow = dow * 86400.0 + hour * 3600.0 + minute * 60.0 + second
    return week, tow


def gps_to_civil(week: int, tow_s: float) -> tuple[int, int, int, int, int, float]:
    """(week, tow_s) -> (year, month, day, hour, minute, second) in the same time scale."""
    days_total = week * 7 + int(tow_s // 86400.0)
    sod = tow_s - (tow_s // 86400.0) * 86400.0
    z = days_total + _GPS_EPOCH_DAYS
    era = z // 146_097
    doe = z - era * 146_097
    yoe = (doe - doe // 1460 + doe // 36524 - doe // 146_096) // 365
    y = yoe + era * 400
    doy = doe - (365 * yoe + yoe // 4 - yoe // 100)
    mp = (5 * doy + 2) // 153
    d = doy - (153 * mp + 2) // 5 + 1
    m = mp + 3 if mp < 10 else mp - 9
    y += m <= 2
    hour = int(sod // 3600)
    minute = int((sod - hour * 3600) // 60)
    second = sod - hour * 3600 - minute * 60
    return int(y), int(m), int(d), hour, minute, second


def gps_seconds(week: np.ndarray | int, tow_s: np.ndarray | float) -> np.ndarray:
    """Continuous GPS seconds since 1980-01-06 (float64; ~0.1 microsecond resolution today)."""
    return np.asarray(week, dtype=np.float64) * SECONDS_PER_WEEK + np.asarray(tow_s, np.float64)


def split_gps_seconds(t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous GPS seconds -> (week, tow_s)."""
    t = np.asarray(t_s, dtype=np.float64)
    week = np.floor(t / SECONDS_PER_WEEK).astype(np.int64)
    return week, t - week * SECONDS_PER_WEEK


def time_diff_s(week_a: np.ndarray | int, tow_a: np.ndarray | float,
                week_b: np.ndarray | int, tow_b: np.ndarray | float) -> np.ndarray:
    """a - b in seconds, computed from week and tow separately to keep precision."""
    return ((np.asarray(week_a, np.int64) - np.asarray(week_b, np.int64)) * SECONDS_PER_WEEK
            + (np.asarray(tow_a, np.float64) - np.asarray(tow_b, np.float64)))


def normalise(week: np.ndarray | int, tow_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Bring tow into [0, 604800) by carrying whole weeks."""
    tow = np.asarray(tow_s, np.float64)
    carry = np.floor(tow / SECONDS_PER_WEEK).astype(np.int64)
    return np.asarray(week, np.int64) + carry, tow - carry * SECONDS_PER_WEEK
