"""Run RTKLIB (2.4.3 through pyrtklib) as an independent reader and solver in tests."""

from __future__ import annotations

from pathlib import Path

import pytest


def rtklib_postpos(out_pos: Path, rover: Path, navs: list[Path], base: Path | None = None,
                   mode: str = "single", systems: str = "GC", elev_mask_deg: float = 15.0) -> Path:
    """RTKLIB's rnx2rtkp core (postpos): single point or code-differential (DGPS)."""
    p = pytest.importorskip("pyrtklib")
    import numpy as np

    opt = p.prcopt_default
    opt.mode = {"single": 0, "dgps": 1}[mode]
    opt.navsys = sum({"G": p.SYS_GPS, "C": p.SYS_CMP, "E": p.SYS_GAL, "J": p.SYS_QZS}[s] for s in systems)
    opt.ionoopt, opt.tropopt = 1, 1
    opt.elmin = float(np.deg2rad(elev_mask_deg))
    opt.refpos = p.POSOPT_RINEX
    sopt = p.solopt_default
    sopt.posf = 1  # ECEF
    fopt = p.filopt_t()
    out = p.Arr1Dchar(1024)
    for i, ch in enumerate(str(out_pos)):
        out[i] = ch
    files = [str(rover)] + ([str(base)] if base is not None else []) + [str(n) for n in navs]
    p.postpos(p.gtime_t(), p.gtime_t(), 0.0, 0.0, opt, sopt, fopt, files, len(files), out, "", "")
    if not Path(out_pos).exists():
        raise RuntimeError(f"RTKLIB wrote no solution to {out_pos}")
    return Path(out_pos)
