"""File-to-solution helpers shared by the CLI and notebooks: read, select, solve.

``snapshot_from_files`` reads RINEX files, checks that the navigation data cover the
observations, and runs LS, WLS or DGNSS. It returns the solution and what it read, so callers
can write whatever outputs they need.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import NavigationCoverageError, PgnssError
from .dgnss import dgnss
from .ephemeris import UNHEALTHY, _healthy
from .observables import CodeObservables, code_observables, missing_ephemeris_summary
from .rinex import NavData, Observations, read_navs, read_obs
from .spp import Method, SnapshotSolution, SppConfig, solve_snapshot
from .time import gps_seconds

log = logging.getLogger("pgnss_graph.spp")


@dataclass
class SnapshotRun:
    """A solution with the data it came from."""

    solution: SnapshotSolution
    rover: Observations
    nav: NavData
    rover_code: CodeObservables
    base: Observations | None = None
    base_pos_ecef_m: np.ndarray | None = None


def parse_systems(text: str | None) -> str:
    """'G,C' or 'GC' -> 'GC'. Raises PgnssError for unknown letters."""
    if not text:
        return "GECJ"
    letters = "".join(ch for ch in text.upper() if ch.isalpha())
    bad = sorted(set(letters) - set("GECJR"))
    if bad:
        raise PgnssError(f"unknown system letter(s) {','.join(bad)} in --systems {text!r} "
                         "(use G GPS, E Galileo, C BeiDou, J QZSS)")
    if "R" in letters:
        log.warning("GLONASS is read but not used for positioning yet; ignoring R in --systems")
        letters = letters.replace("R", "")
    if not letters:
        raise PgnssError("--systems selects no usable system")
    return letters


def parse_xyz(text: str) -> np.ndarray:
    """'X,Y,Z' (ECEF metres) -> (3,) array."""
    try:
        vals = np.array([float(v) for v in text.replace(" ", ",").split(",") if v])
    except ValueError:
        raise PgnssError(f"cannot read a position from {text!r}: expected X,Y,Z in ECEF metres") from None
    if vals.size != 3 or not np.all(np.isfinite(vals)) or np.linalg.norm(vals) < 6.0e6:
        raise PgnssError(f"{text!r} is not an ECEF position near the Earth's surface (X,Y,Z metres)")
    from ..frames import HEIGHT_RANGE_M, ecef_to_geodetic

    h = float(ecef_to_geodetic(vals)[2])
    if not HEIGHT_RANGE_M[0] <= h <= HEIGHT_RANGE_M[1]:
        raise PgnssError(f"{text!r} is not an ECEF position near the Earth's surface (X,Y,Z metres): "
                         f"{h:.0f} m from the ellipsoid")
    return vals


def check_nav_coverage(obs: Observations, nav: NavData, co: CodeObservables) -> None:
    """Raise if the navigation data cannot serve any observation epoch."""
    span = nav.time_span()
    t_obs = gps_seconds(obs.epoch_week, obs.epoch_tow_s)
    files = ", ".join(str(p) for p in nav.paths)
    if span is None:
        raise NavigationCoverageError(f"{files}: no GPS/Galileo/BeiDou/QZSS ephemeris in the "
                                      "navigation file(s)")
    if not np.any(co.usable) and np.any(co.status == UNHEALTHY):
        eph = nav.eph
        used = np.isin(eph.system, np.unique(co.system[co.status == UNHEALTHY]))
        n_bad = int(np.sum(~_healthy(eph)[used]))
        if n_bad == int(np.sum(used)):
            raise NavigationCoverageError(
                f"{files}: all {n_bad} ephemerides of the observed satellites are flagged unhealthy "
                "(SV health not 0): no observation can be used")
    if not np.any(co.usable):
        raise NavigationCoverageError(
            f"{files}: ephemerides span GPS seconds {span[0]:.0f}-{span[1]:.0f} (toe) but "
            f"{obs.path} spans {t_obs.min():.0f}-{t_obs.max():.0f}: no observation can be used "
            "(wrong day, or wrong systems?)")


def snapshot_from_files(obs_path: str | Path, nav_paths: list[str | Path],
                        method: Method | str = Method.WLS, systems: str = "GECJ",
                        elev_mask_deg: float | None = None, base_obs_path: str | Path | None = None,
                        base_pos_ecef_m: np.ndarray | None = None,
                        config: SppConfig | None = None) -> SnapshotRun:
    """Read RINEX files and compute LS / WLS / DGNSS solutions for every rover epoch.

    Parameters
    ----------
    obs_path : rover RINEX observation file
    nav_paths : navigation file(s), merged
    method : 'ls', 'wls' or 'dgnss'
    systems : constellation letters to use
    elev_mask_deg : elevation mask (default from :class:`SppConfig`)
    base_obs_path : base RINEX observation file (DGNSS)
    base_pos_ecef_m : base antenna ECEF position; default the base header's APPROX POSITION
    config : full solver settings (overrides ``elev_mask_deg``)
    """
    m = Method(method)
    cfg = config or SppConfig.for_method(m, elev_mask_deg=elev_mask_deg)
    rover = read_obs(obs_path)
    nav = read_navs(list(nav_paths))
    rc = code_observables(rover, nav, systems)
    check_nav_coverage(rover, nav, rc)
    for sat, why in missing_ephemeris_summary(rc).items():
        log.warning("%s: %s is tracked but never used (%s)", rover.path, sat, why)
    x0 = rover.header.approx_pos_ecef_m
    if m is Method.DGNSS:
        if base_obs_path is None:
            raise PgnssError("--method dgnss needs --base BASE_OBS")
        base = read_obs(base_obs_path)
        bpos = base_pos_ecef_m if base_pos_ecef_m is not None else base.header.approx_pos_ecef_m
        if bpos is None:
            raise PgnssError(f"{base.path}: the header has no APPROX POSITION XYZ; give the base "
                             "position with --base-pos X,Y,Z")
        bc = code_observables(base, nav, systems)
        sol = dgnss(rc, bc, bpos, cfg, nav, x0_ecef_m=x0)
        return SnapshotRun(sol, rover, nav, rc, base, np.asarray(bpos, float))
    sol = solve_snapshot(rc, cfg, nav, x0_ecef_m=x0, method=m.value)
    return SnapshotRun(sol, rover, nav, rc)
