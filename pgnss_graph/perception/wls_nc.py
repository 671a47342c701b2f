"""WLS-NC's geometry rescue: restore the least-attenuated excluded signals where NLOS exclusion
would leave an epoch with too few satellites or a GDOP past the snapshot gate."""

from __future__ import annotations

import numpy as np

from ..frames import azimuth_elevation


def restore_for_geometry(rc, extra_var_m2: np.ndarray, systems, sigma_m: float,
                          pos_ecef_m: np.ndarray | None = None, max_gdop: float = 30.0,
                          elev_mask_deg: float = 0.0) -> np.ndarray:
    """Per-record extra variance (m^2, inf = excluded) with the fewest excluded signals restored.

    Pure exclusion leaves some canyon epochs with fewer satellites than unknowns (3 + one clock per
    constellation), or with a geometry whose GDOP fails the snapshot's gate, and loses them. In
    such an epoch the excluded signals with the highest C/N0 (the least attenuated, so the
    likeliest to be LOS or short-delay) come back, down-weighted to ``sigma_m``, one at a time,
    until the epoch has one more signal than unknowns and (when ``pos_ecef_m`` (n_epochs, 3), the
    receiver positions to compute the geometry at, is given) a GDOP within ``max_gdop``.
    """
    var = extra_var_m2.copy()
    el = np.full(rc.epoch.size, np.pi / 2)
    if pos_ecef_m is not None:
        for e in range(rc.n_epochs):
            m = rc.epoch == e
            if np.isfinite(pos_ecef_m[e]).all():
                _, el[m] = azimuth_elevation(pos_ecef_m[e], np.where(np.isfinite(rc.sat_pos_ecef_m[m]),
                                                                       rc.sat_pos_ecef_m[m], 1e7))
    above = rc.usable & (el >= np.deg2rad(elev_mask_deg))

    def gdop(idx: np.ndarray, e: int) -> float:
        if pos_ecef_m is None or not np.isfinite(pos_ecef_m[e]).all():
            return 0.0
        u = rc.sat_pos_ecef_m[idx] - pos_ecef_m[e]
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        sy = sorted(set(rc.system[idx]))
        G = np.column_stack([-u] + [(rc.system[idx] == q).astype(float) for q in sy])
        try:
            return float(np.sqrt(np.trace(np.linalg.inv(G.T @ G))))
        except np.linalg.LinAlgError:
            return np.inf

    for e in range(rc.n_epochs):
        m = np.nonzero((rc.epoch == e) & above)[0]
        cand = m[~np.isfinite(var[m])]
        if cand.size == 0:
            continue
        cand = cand[np.argsort(-np.where(np.isfinite(rc.cn0_dbhz[cand]), rc.cn0_dbhz[cand], -np.inf), kind="stable")]
        for c in [None] + list(cand):
            if c is not None:
                var[c] = sigma_m ** 2
            kept = m[np.isfinite(var[m])]
            need = 3 + len(set(rc.system[kept]) & set(systems))
            if kept.size >= need + 1 and gdop(kept, e) <= max_gdop:
                break
    return var


__all__ = ["restore_for_geometry"]
