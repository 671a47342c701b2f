"""Writing solutions: the pgnss solution CSV (DESIGN section 12) and RTKLIB-style ``.pos``.

Files are written to a temporary name in the target folder and renamed when complete, so a
crash never leaves a partial file that looks finished.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, TextIO

import numpy as np

from .. import __version__
from ..errors import OutputError
from ..frames import ecef_to_geodetic
from ..gnss.time import gps_to_civil, normalise

CSV_COLUMNS = ("gps_week", "tow_s", "status", "x_m", "y_m", "z_m", "lat_deg", "lon_deg",
               "height_m", "n_sat", "hdop")


def _existing_ancestor(p: Path, flag: str | None, target: Path) -> Path:
    """The nearest folder of ``p`` (itself included) that exists; an ancestor that is a file
    raises :class:`OutputError`."""
    q = p
    while not q.exists():
        if q.parent == q:
            break
        q = q.parent
    if not q.is_dir():
        raise OutputError(target, f"{q} is a file, not a folder", flag)
    return q


def _probe(folder: Path, target: Path, flag: str | None) -> None:
    """Create and remove a file in ``folder``: the only test that holds for root, read-only
    mounts and ACLs alike."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".pgnss-probe-", dir=folder)
    except OSError as exc:
        raise OutputError(target, f"cannot write in {folder} ({exc.strerror})", flag) from None
    os.close(fd)
    os.unlink(tmp)


def check_writable_file(path: str | Path, flag: str | None = None) -> Path:
    """Raise :class:`OutputError` unless ``path`` can be written as a file (its folder exists or
    can be created, and is writable); nothing is created. Call it for every output of a command
    before writing the first one."""
    p = Path(path)
    if p.is_dir() or str(path).endswith(("/", os.sep)):
        raise OutputError(p, "is a folder, expected a file name", flag)
    _probe(_existing_ancestor(p.absolute().parent, flag, p), p, flag)
    return p


def check_writable_folder(path: str | Path, flag: str | None = None) -> Path:
    """Raise :class:`OutputError` unless ``path`` is a writable folder or can be created as one."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputError(p, "exists and is a file, expected a folder", flag)
    _probe(_existing_ancestor(p.absolute(), flag, p), p, flag)
    return p


@contextmanager
def atomic_write(path: str | Path) -> Iterator[TextIO]:
    """Open ``path`` for writing through a temporary file renamed into place on success.

    A destination that cannot be written raises :class:`OutputError` naming it."""
    target = Path(path)
    if target.is_dir():
        raise OutputError(target, "is a folder, expected a file name")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    except OSError as exc:
        raise OutputError(target, f"cannot write ({exc.strerror})") from None
    try:
        with os.fdopen(fd, "w", newline="\n") as f:
            yield f
        try:
            os.replace(tmp, target)
        except OSError as exc:
            raise OutputError(target, f"cannot write ({exc.strerror})") from None
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def json_safe(obj):
    """``obj`` with NaN / infinity as None (null) and numpy scalars as Python numbers: JSON has
    no NaN, and a reader (``jq``, JavaScript, ``json.loads(strict)``) rejects it."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def write_json(path: str | Path, obj) -> Path:
    """Write ``obj`` as indented JSON (atomically); non-finite numbers become null."""
    with atomic_write(path) as f:
        json.dump(json_safe(obj), f, indent=2, allow_nan=False)
        f.write("\n")
    return Path(path)


def write_solution_csv(path: str | Path, week: np.ndarray, tow_s: np.ndarray, status: np.ndarray,
                       pos_ecef_m: np.ndarray, n_sat: np.ndarray, hdop: np.ndarray) -> Path:
    """Write the solution CSV: one row per epoch; unavailable epochs have empty coordinates.

    Parameters
    ----------
    week, tow_s : (n,) GPS week and time of week of each epoch
    status : (n,) 'fix', 'dgnss', ... or 'unavailable'
    pos_ecef_m : (n, 3) antenna ECEF position (ignored where unavailable)
    n_sat : (n,) satellites used;  hdop : (n,) horizontal DOP (NaN -> empty)
    """
    week, tow = normalise(week, tow_s)
    pos = np.asarray(pos_ecef_m, float)
    ok = (np.asarray(status) != "unavailable") & np.isfinite(pos).all(axis=1)
    lat, lon, h = ecef_to_geodetic(np.where(ok[:, None], pos, [[6378137.0, 0.0, 0.0]]))
    with atomic_write(path) as f:
        f.write(",".join(CSV_COLUMNS) + "\n")
        for i in range(week.size):
            if ok[i]:
                hd = f"{hdop[i]:.2f}" if np.isfinite(hdop[i]) else ""
                f.write(f"{week[i]},{tow[i]:.4f},{status[i]},{pos[i, 0]:.4f},{pos[i, 1]:.4f},"
                        f"{pos[i, 2]:.4f},{np.rad2deg(lat[i]):.9f},{np.rad2deg(lon[i]):.9f},"
                        f"{h[i]:.4f},{int(n_sat[i])},{hd}\n")
            else:
                f.write(f"{week[i]},{tow[i]:.4f},unavailable,,,,,,,0,\n")
    return Path(path)


def write_pos(path: str | Path, week: np.ndarray, tow_s: np.ndarray, status: np.ndarray,
              pos_ecef_m: np.ndarray, n_sat: np.ndarray, cov_ecef_m2: np.ndarray | None,
              inputs: list[str], mode: str) -> Path:
    """Write an RTKLIB-style ``.pos`` (ECEF, GPST calendar time) that RTKPLOT opens.

    Only available epochs are written (RTKLIB's convention). Q is 4 for DGNSS, 5 for single.
    """
    week, tow = normalise(week, tow_s)
    pos = np.asarray(pos_ecef_m, float)
    ok = (np.asarray(status) != "unavailable") & np.isfinite(pos).all(axis=1)
    idx = np.nonzero(ok)[0]
    with atomic_write(path) as f:
        f.write(f"% program   : pgnss_graph {__version__}\n")
        for p in inputs:
            f.write(f"% inp file  : {p}\n")
        if idx.size:
            for label, i in (("obs start", idx[0]), ("obs end  ", idx[-1])):
                y, mo, d, hh, mi, ss = gps_to_civil(int(week[i]), float(tow[i]))
                f.write(f"% {label} : {y:04d}/{mo:02d}/{d:02d} {hh:02d}:{mi:02d}:{ss:04.1f} GPST "
                        f"(week{week[i]:04d} {tow[i]:8.1f}s)\n")
        f.write(f"% pos mode  : {mode}\n%\n")
        f.write("% (x/y/z-ecef=WGS84,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)\n")
        f.write("%  GPST                      x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   "
                "sdx(m)   sdy(m)   sdz(m)  sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio\n")
        for i in idx:
            y, mo, d, hh, mi, ss = gps_to_civil(int(week[i]), float(tow[i]))
            q = 4 if status[i] == "dgnss" else 5
            c = cov_ecef_m2[i] if cov_ecef_m2 is not None else np.zeros((3, 3))
            c = np.where(np.isfinite(c), c, 0.0)
            sd = np.sqrt(np.maximum(np.diag(c), 0.0))

            def sq(v: float) -> float:
                return float(np.sign(v) * np.sqrt(abs(v)))

            f.write(f"{y:04d}/{mo:02d}/{d:02d} {hh:02d}:{mi:02d}:{ss:06.3f} "
                    f"{pos[i, 0]:14.4f} {pos[i, 1]:14.4f} {pos[i, 2]:14.4f} {q:3d} {int(n_sat[i]):3d} "
                    f"{sd[0]:8.4f} {sd[1]:8.4f} {sd[2]:8.4f} {sq(c[0, 1]):8.4f} {sq(c[1, 2]):8.4f} "
                    f"{sq(c[2, 0]):8.4f} {0.0:6.2f} {0.0:6.1f}\n")
    return Path(path)


def write_epoch_errors(path: str | Path, t_gps_s: np.ndarray, names: list[str], h_err_m: np.ndarray) -> Path:
    """``errors.csv`` of a run folder: one row per evaluation epoch (GPS seconds), one column of
    horizontal error (m) per trajectory, empty where it has no solution (atomically)."""
    with atomic_write(path) as f:
        f.write(",".join(["t_gps_s"] + [f"{n}_h_err_m" for n in names]) + "\n")
        for t, row in zip(t_gps_s, h_err_m):
            f.write(",".join([f"{t:.4f}"] + ["" if not np.isfinite(v) else f"{v:.4f}" for v in row]) + "\n")
    return Path(path)


def read_epoch_errors(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """What :func:`write_epoch_errors` wrote: trajectory -> (t_gps_s (n,), h_err_m (n,), NaN
    where none). Raises :class:`~pgnss_graph.errors.InputFileError` naming the file when it is
    not such a table."""
    from ..errors import InputFileError

    path = Path(path)
    try:
        lines = path.read_text().splitlines()
        head = lines[0].split(",")
        if head[0] != "t_gps_s" or not all(h.endswith("_h_err_m") for h in head[1:]):
            raise ValueError(f"header {lines[0]!r} is not t_gps_s,<name>_h_err_m,...")
        vals = np.array([[float(v) if v else np.nan for v in ln.split(",")] for ln in lines[1:]], float)
        vals = vals.reshape(len(lines) - 1, len(head))
    except (OSError, IndexError, ValueError) as exc:
        raise InputFileError(path, f"not a per-epoch error table: {exc}") from exc
    return {h[: -len("_h_err_m")]: (vals[:, 0], vals[:, j]) for j, h in enumerate(head) if j}
