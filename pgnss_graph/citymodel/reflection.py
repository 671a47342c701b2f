"""Single-bounce specular reflections on vertical walls by the mirror-image method (DESIGN 4).

For an antenna A at perpendicular distance alpha in front of a wall (outward normal n) and a
satellite in direction s (unit, plane wave) also in front of it (s . n > 0), the image antenna is
A' = A - 2 alpha n; the reflection point P = A' + (alpha / s.n) s must lie inside the wall
rectangle; the excess path is 2 alpha (s . n) = 2 alpha cos(el) cos(daz), daz the angle between
the satellite azimuth and the wall normal. Used by the corrections (walls detected in LiDAR
scans, the city model). The simulator does not use it: it has its own propagation model
(``sim/propagation.py``: diffraction, single and double bounces by received power), so a
correction that assumes the shortest single reflection is judged against signals that need not
obey it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .mesh import Walls


def specular_reflections(a_enu: np.ndarray, s_enu: np.ndarray, walls: Walls, max_dist: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Specular reflection candidates of satellites s (n, 3) on walls for antenna a (3,).

    Returns (sat index, wall index, reflection point (k, 3), excess (k,)) of geometrically valid
    pairs (antenna and satellite in front of the wall, point inside the rectangle); the legs are
    not checked here.
    """
    p0 = np.column_stack([walls.p0, walls.z0])
    # Distance from the antenna to each wall segment (2-D) for a cheap range cut.
    d2 = walls.p1 - walls.p0
    seg_len = np.linalg.norm(d2, axis=1)
    u = np.clip(np.einsum("ij,ij->i", a_enu[None, :2] - walls.p0, d2) / seg_len**2, 0.0, 1.0)
    near = np.linalg.norm(walls.p0 + u[:, None] * d2 - a_enu[None, :2], axis=1) < max_dist
    w_idx = np.nonzero(near)[0]
    if w_idx.size == 0 or s_enu.shape[0] == 0:
        z = np.zeros(0, int)
        return z, z, np.zeros((0, 3)), np.zeros(0)
    nrm = walls.normal[w_idx]
    alpha = np.einsum("ij,ij->i", a_enu[None, :] - p0[w_idx], nrm)  # antenna distance, (w,)
    c = s_enu @ nrm.T  # (s, w) = cos(el) cos(daz)
    ok = (alpha[None, :] > 0.2) & (c > 1e-3)
    si, wj = np.nonzero(ok)
    if si.size == 0:
        z = np.zeros(0, int)
        return z, z, np.zeros((0, 3)), np.zeros(0)
    wk = w_idx[wj]
    al = alpha[wj]
    cc = c[si, wj]
    image = a_enu[None, :] - 2.0 * al[:, None] * walls.normal[wk]
    p = image + (al / cc)[:, None] * s_enu[si]
    along = np.einsum("ij,ij->i", p[:, :2] - walls.p0[wk], d2[wk]) / seg_len[wk]
    inside = (along >= 0.0) & (along <= seg_len[wk]) & (p[:, 2] >= walls.z0[wk]) & (p[:, 2] <= walls.z1[wk])
    return si[inside], wk[inside], p[inside], 2.0 * al[inside] * cc[inside]


def shortest_free_reflection(a_enu: np.ndarray, s_enu: np.ndarray, walls: Walls, max_dist: float,
                             free: Callable[[np.ndarray, np.ndarray, np.ndarray | float], np.ndarray]
                             ) -> np.ndarray:
    """(n,) shortest excess path (m) of a single-bounce reflection on ``walls`` whose two legs are
    free; inf where no wall gives one.

    ``free(origins (k, 3), unit directions (k, 3), t_far)`` says which rays reach ``t_far`` (m)
    unobstructed: the simulator's true world at the epoch's time, or a city model's ray scene.
    The legs start just off the reflection point: towards the satellite (unbounded) and back to
    the antenna (up to 0.1 m short of it).
    """
    s = np.asarray(s_enu, float).reshape(-1, 3)
    best = np.full(len(s), np.inf)
    if len(s) == 0 or len(walls) == 0:
        return best
    a = np.asarray(a_enu, float)
    si, _, p, exc = specular_reflections(a, s, walls, max_dist)
    if si.size == 0:
        return best
    to_a = a[None, :] - p
    d_a = np.linalg.norm(to_a, axis=1)
    to_a /= d_a[:, None]
    start = p + 0.05 * to_a  # leg origins just off the wall
    ok = free(start, s[si], np.inf)
    ok &= free(start, to_a, d_a - 0.1)
    np.minimum.at(best, si[ok], exc[ok])
    return best
