"""Surface and edge features of a LiDAR scan, and the position covariance they imply.

Shetty & Gao eqs. (2)-(14), with the relations of DESIGN 5:

- curvature per point along its ring (eq. 2, the LOAM form): c_i = ||sum_{j in S}(X_i - X_j)||
  / (|S| ||X_i||) over ``half_window`` neighbours on each side;
- features are chosen on at most ``max_lines`` scan lines (every k-th line of a denser sensor,
  k = floor(lines / max_lines); the normals and edge directions still use the lines next to
  each chosen one, see ``FeatureSettings.max_lines``);
- each ring split into 4 azimuth sectors; in each, the lowest-curvature points are surfaces and
  the highest are edges; the neighbours of a chosen point are suppressed; points next to a range
  discontinuity (occlusion boundaries, stray returns) and points on surfaces seen at grazing
  incidence (beam nearly parallel to the surface: LOAM's second exclusion) are never chosen;
- surface j: normal u_j from a patch around it (its curvature window and its nearest points in
  the scan lines above and below; the paper's 9 nearest neighbours lie along one scan line on a
  spinning LiDAR, see ``_surface_normals``); basis V = [u n m] (eqs. 3-6); covariance
  R_u = V diag(d a_u, d b_u, d b_u) V^T (eqs. 7-8) with a_u << b_u: small along the normal;
- edge j: direction e_j from the nearest edge points in the rings above and below; V = [e n m]
  (eqs. 9-11); R_e = V diag(d a_e, d b_e, d b_e) V^T (eqs. 12-13) with a_e >> b_e: large along
  the edge, which constrains only the directions across it;
- combined as information: R_L = (sum R_u^-1 + sum R_e^-1)^-1 (eq. 14), in the LiDAR frame.

d is the point's range: far points are sparser, so less reliable. The constants only fix the
shape; their scale is calibrated (``calibration``) because (14) treats every feature as
independent, which they are not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict
from scipy.spatial import cKDTree

from ..linalg import cross_rows
from .budget import line_stride

SURFACE, EDGE = 0, 1


class FeatureSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    half_window: int = 5
    n_surface_per_sector: int = 4
    n_edge_per_sector: int = 2
    surface_max_curvature: float = 0.005
    edge_min_curvature: float = 0.05
    max_range_jump: float = 0.1  # relative range jump to a neighbour that marks a discontinuity
    # angle between the beam and the surface normal along the sweep (from the point spacing)
    # beyond which a point is not chosen (LOAM excludes beams nearly parallel to the surface)
    max_incidence_deg: float | None = 75.0
    edge_link_m: float = 1.0
    normal_per_line: int = 3  # nearest points taken from each neighbouring scan line for a normal
    normal_link_rel: float = 0.25  # farthest of them, as a fraction of the point's range
    normal_max_disagreement_deg: float = 10.0  # normals from the line above and below must agree
    min_range_m: float = 2.0
    max_range_m: float = 80.0
    # features are chosen per line and sector, so a 64- or 128-beam sensor gives two or four
    # times the features of the 32-beam one the defaults and the covariance's scale were
    # calibrated on: four times the cost of the normals, and (eq. 14 counts every feature as
    # independent, which neighbouring lines on the same wall are not) a match stated twice as
    # sure. Denser sensors choose on every k-th line (k = floor(lines / max_lines), ``lidar.budget``); their
    # normals and edge directions still come from the lines right next to the chosen one.
    # None: every line.
    max_lines: int | None = 32
    a_u: float = 1e-3
    b_u: float = 1.0
    a_e: float = 1.0
    b_e: float = 1e-3


@dataclass
class Features:
    """Feature points of one scan (LiDAR frame).

    Attributes
    ----------
    points : (f, 3) metres
    kind : (f,) SURFACE or EDGE
    axis : (f, 3) unit surface normal (SURFACE) or edge direction (EDGE)
    range_m : (f,)
    """

    points: np.ndarray
    kind: np.ndarray
    axis: np.ndarray
    range_m: np.ndarray

    def __len__(self) -> int:
        return int(self.kind.size)

    def subset(self, mask: np.ndarray) -> "Features":
        return Features(self.points[mask], self.kind[mask], self.axis[mask], self.range_m[mask])

    def transformed(self, R: np.ndarray, t: np.ndarray) -> "Features":
        return Features(self.points @ R.T + t, self.kind, self.axis @ R.T, self.range_m)


def rings_of(points: np.ndarray, ring: np.ndarray | None = None, back_tol_rad: float = 0.1) -> np.ndarray:
    """(n,) ring (scan line) index per point.

    - the ``ring`` field when there is one;
    - else, for ring-by-ring storage (KITTI: each scan line sweeps the azimuth once, starting
      and ending behind the sensor), a new ring each time the point order crosses the azimuth
      +-pi line forwards. The sweep direction is that of the median step (KITTI's azimuth
      increases). Jitter at the back (a line overshooting +-pi by a few points, or the next one
      starting just before it) makes the order cross back and forth; a backward crossing between
      points within ``back_tol_rad`` of the line cancels one forward crossing, so the count
      stays one per scan line (at most a few points at the back land in the neighbouring line);
      a forward gap in a line (no returns over part of the sweep) is not a crossing;
    - else (16-256 lines not found: column-ordered or shuffled points) 0.5 deg elevation bins.
    """
    if ring is not None:
        r = np.asarray(ring, np.int64)
        if r.shape != (len(points),):
            raise ValueError(f"ring has shape {r.shape}, the points are {len(points)}")
        return r
    az = np.arctan2(points[:, 1], points[:, 0])
    if az.size >= 2:
        d = np.diff(az)
        sense = 1.0 if np.median((d + np.pi) % (2 * np.pi) - np.pi) >= 0 else -1.0
        a, d = sense * az, sense * d
        fwd = d < -np.pi
        back = (d > np.pi) & (a[:-1] < -np.pi + back_tol_rad) & (a[1:] > np.pi - back_tol_rad)
        r = np.concatenate([[0], np.cumsum(fwd.astype(np.int64) - back.astype(np.int64))])
        n_lines = int(r.max() - r.min()) + 1
        if 16 <= n_lines <= 256:
            return r - r.min()
    el = np.degrees(np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1])))
    return np.round(el / 0.5).astype(np.int64)


def extract_features(points: np.ndarray, ring: np.ndarray | None = None,
                     s: FeatureSettings | None = None) -> Features:
    """Surface and edge features of a scan (LiDAR frame, (n, 3) metres).

    Non-finite points are dropped (before the scan lines are found, so they do not break the
    azimuth order); a scan with fewer than 50 usable points has no features (empty result).
    """
    s = s or FeatureSettings()
    p = np.asarray(points, float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be an (n, 3) array of x, y, z, got shape {p.shape}")
    if ring is not None and np.shape(ring) != (len(p),):
        raise ValueError(f"ring has shape {np.shape(ring)}, the points are {len(p)}")
    ok = np.isfinite(p).all(axis=1)
    p = p[ok]
    r_all = rings_of(p, None if ring is None else np.asarray(ring)[ok])
    rng = np.linalg.norm(p, axis=1)
    keep = (rng >= s.min_range_m) & (rng <= s.max_range_m)
    p, r_all, rng = p[keep], r_all[keep], rng[keep]
    if len(p) < 50:
        return _empty()
    w = s.half_window
    L = _scan_lines(p, r_all, rng, s)
    x, curv, valid = L.x, L.curv, L.valid
    sel_q: list[int] = []
    sel_kind: list[int] = []
    sel_ring: list[int] = []
    edge_cand = {}
    taken = np.zeros(len(x), bool)
    stride = line_stride(len(L.rings), s.max_lines)
    for rr, a, b in zip(L.rings, L.starts, L.ends):
        if b - a < 4 * (2 * w + 1):
            continue
        edge_cand[rr] = x[a:b][valid[a:b] & (curv[a:b] > s.edge_min_curvature)]
        if rr % stride:
            continue  # a line between the chosen ones: only its edge candidates are used
        for sec in range(4):
            m = a + np.nonzero(valid[a:b] & (L.sector[a:b] == sec))[0]
            if m.size == 0:
                continue
            order = m[np.argsort(curv[m])]
            c_order = curv[order].tolist()
            for kind, cand, cv, limit in ((EDGE, order[::-1].tolist(), c_order[::-1], s.n_edge_per_sector),
                                          (SURFACE, order.tolist(), c_order, s.n_surface_per_sector)):
                got = 0
                for q, c in zip(cand, cv):
                    if got >= limit:
                        break
                    if kind == EDGE and c <= s.edge_min_curvature:
                        break
                    if kind == SURFACE and c >= s.surface_max_curvature:
                        break
                    if taken[q]:
                        continue
                    sel_q.append(q)
                    sel_kind.append(kind)
                    sel_ring.append(rr)
                    taken[max(a, q - w):min(q + w + 1, b)] = True
                    got += 1
    if not sel_q:
        return _empty()
    q_sel = np.array(sel_q)
    fp = x[q_sel]
    kind = np.array(sel_kind)
    fr = np.array(sel_ring)
    axis = np.zeros_like(fp)
    good = np.ones(len(fp), bool)
    su = np.nonzero(kind == SURFACE)[0]
    if su.size:
        win = x[q_sel[su, None] + np.arange(-w, w + 1)]  # each surface point's curvature window
        axis[su], good[su] = _surface_normals(fp[su], fr[su], win, L.line_points(p), s)
    ed = np.nonzero(kind == EDGE)[0]
    if ed.size:
        axis[ed], good[ed] = _edge_directions(fp[ed], fr[ed], edge_cand, s.edge_link_m)
    out = Features(fp, kind, axis, np.linalg.norm(fp, axis=1))
    return out.subset(good)


@dataclass
class _Lines:
    """The scan's points ``x`` sorted by line, then azimuth, with each line's slice
    [starts[k], ends[k]) and per point its curvature, whether it may be chosen and its azimuth
    sector (0-3). ``x = p[order]`` for the scan ``p``."""

    order: np.ndarray
    rings: list[int]
    starts: list[int]
    ends: list[int]
    x: np.ndarray
    curv: np.ndarray
    valid: np.ndarray
    sector: np.ndarray

    def line_points(self, p: np.ndarray) -> dict[int, np.ndarray]:
        """Each line's points in the scan's order (as ``p[r_all == ring]``)."""
        out = {}
        for rr, a, b in zip(self.rings, self.starts, self.ends):
            out[rr] = p[np.sort(self.order[a:b])]
        return out


def _scan_lines(p: np.ndarray, r_all: np.ndarray, rng: np.ndarray, s: FeatureSettings) -> _Lines:
    """Curvature (eq. 2) and the exclusions of every point, all lines at once.

    Vectorised over the whole scan; only the window sums' cumulative sums run per line, so each
    line's values are bit for bit those of a per-line computation (a cumulative sum over the
    whole scan would carry the earlier lines' totals into the rounding).
    """
    w = s.half_window
    az_all = np.arctan2(p[:, 1], p[:, 0])
    order = np.lexsort((az_all, r_all))  # by line, then azimuth; ties in the scan's order
    ring_sorted = r_all[order]
    rings, starts = np.unique(ring_sorted, return_index=True)
    ends = np.append(starts[1:], len(order))
    x = p[order]
    d = rng[order]
    az = az_all[order]
    N = len(x)
    pos = np.arange(N) - np.repeat(starts, ends - starts)  # position within the line
    n_line = np.repeat(ends - starts, ends - starts)
    # window sums minus the point, from per-line cumulative sums (a leading zero per line)
    cs = np.empty((N + len(rings), 3))
    for k, (a, b) in enumerate(zip(starts, ends)):
        cs[a + k] = 0.0
        np.cumsum(x[a:b], axis=0, out=cs[a + k + 1:b + k + 1])
    base = np.repeat(starts + np.arange(len(rings)), ends - starts)  # line's row in cs
    inner = (pos >= w) & (pos < n_line - w)
    g = np.nonzero(inner)[0]
    win = cs[base[g] + pos[g] + w + 1] - cs[base[g] + pos[g] - w]
    curv = np.full(N, np.nan)
    curv[g] = np.linalg.norm(2 * w * x[g] - (win - x[g]), axis=1) / (2 * w * d[g])
    same = ring_sorted[1:] == ring_sorted[:-1]  # consecutive sorted points in the same line
    jump = (np.abs(np.diff(d)) > s.max_range_jump * np.minimum(d[1:], d[:-1])) & same
    # a discontinuity between any two consecutive points of the window [i - w, i + w]
    cj = np.concatenate([[0], np.cumsum(jump)])
    lo = np.arange(N) - pos + np.maximum(pos - w, 0)
    hi = np.arange(N) - pos + np.minimum(pos + w, n_line - 1)
    bad = (cj[hi] - cj[lo]) > 0
    # beam nearly parallel to the surface (LOAM's second exclusion): consecutive points
    # are spaced 1/cos(incidence) times the spacing d.daz seen at normal incidence; there
    # the curvature of a flat surface is not small (the spacing grows along the window), so
    # a featureless wall would give "edges" claiming information along the wall
    if s.max_incidence_deg is not None and N > 1:
        gap = np.linalg.norm(np.diff(x, axis=0), axis=1)
        normal_gap = np.minimum(d[1:], d[:-1]) * np.diff(az)
        with np.errstate(divide="ignore", invalid="ignore"):
            steep = np.where(normal_gap > 0, gap / normal_gap, 1.0) > 1.0 / np.cos(np.radians(s.max_incidence_deg))
        steep &= same  # a line's first and last points have a neighbour on one side only
        graze = np.zeros(N, bool)
        graze[1:-1] = steep[:-1] & steep[1:]
        bad |= graze
    valid = np.isfinite(curv) & ~bad
    sector = np.minimum(((az + np.pi) / (2 * np.pi) * 4).astype(int), 3)
    return _Lines(order, [int(r) for r in rings], starts.tolist(), ends.tolist(), x, curv, valid, sector)


def _edge_directions(fp: np.ndarray, fr: np.ndarray, edge_cand: dict[int, np.ndarray],
                     link_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Directions (e, 3) of edge points from the nearest edge candidates in the lines above and
    below (within ``link_m``), and whether each has one: through both neighbours when both are
    there, else from the point to the one there is."""
    ends = np.full((2, len(fp), 3), np.nan)
    wanted = {int(r) + dr for r in np.unique(fr) for dr in (-1, 1)}
    trees = {rr: cKDTree(c) for rr, c in edge_cand.items() if len(c) and rr in wanted}
    for side, dr in enumerate((1, -1)):
        for rr in np.unique(fr):
            t = trees.get(int(rr) + dr)
            if t is None:
                continue
            rows = np.nonzero(fr == rr)[0]
            dist, ii = t.query(fp[rows])
            near = dist <= link_m
            ends[side, rows[near]] = edge_cand[int(rr) + dr][ii[near]]
    has = np.isfinite(ends[:, :, 0])
    v = np.zeros_like(fp)
    both = has[0] & has[1]
    v[both] = ends[0, both] - ends[1, both]
    for side in range(2):
        only = has[side] & ~has[1 - side]
        v[only] = ends[side, only] - fp[only]
    nv = np.linalg.norm(v, axis=1)
    good = nv >= 1e-6
    axis = np.zeros_like(fp)
    axis[good] = v[good] / nv[good, None]
    return axis, good


def _pca(pts: np.ndarray) -> np.ndarray:
    """(f, 3, 3) eigenvectors (columns, ascending eigenvalue) of the scatter of (f, k, 3) point
    sets; NaN rows are left out."""
    have = np.isfinite(pts[:, :, 0])
    mean = np.nansum(pts, axis=1) / np.maximum(have.sum(axis=1), 1)[:, None]
    q = np.where(have[:, :, None], pts - mean[:, None, :], 0.0)
    return np.linalg.eigh(np.einsum("fki,fkj->fij", q, q))[1]


def _surface_normals(fp: np.ndarray, fr: np.ndarray, win: np.ndarray, line_points: dict[int, np.ndarray],
                     s: FeatureSettings) -> tuple[np.ndarray, np.ndarray]:
    """Normals (f, 3) of surface points and whether each is usable (f,).

    Shetty takes the 9 nearest neighbours, but on a spinning LiDAR the azimuth step is much finer
    than the line spacing, so those 9 lie along the point's own scan line and the plane across
    it is fixed by the noise (16 deg median error on KITTI ground points). Here the patch is the
    point's curvature window in its own line (known to be smooth) plus its ``normal_per_line``
    nearest points in each neighbouring line, within ``normal_link_rel`` x range. Each
    neighbouring line gives a normal (line tangent x direction to that line); when they disagree
    by more than ``normal_max_disagreement_deg`` the patch straddles a crease and the point is
    not used. A point with only one usable neighbouring line is not used either: its own line
    lies in every plane through it, so nothing tells a tilted plane from a crease.
    """
    k = s.normal_per_line
    f = len(fp)
    tangent = _pca(win)[:, :, 2]
    adj = np.full((2, f, k, 3), np.nan)
    lines = {}
    for rr in {int(r) + dr for r in np.unique(fr) for dr in (-1, 1)}:
        pts = line_points.get(rr)
        if pts is not None and len(pts) >= k:
            lines[rr] = (pts, cKDTree(pts))
    for side, dr in enumerate((-1, 1)):
        for rr in np.unique(fr):
            if int(rr) + dr not in lines:
                continue
            line, tree = lines[int(rr) + dr]
            rows = np.nonzero(fr == rr)[0]
            dist, ii = tree.query(fp[rows], k=k)
            near = dist.reshape(len(rows), k).max(axis=1) <= s.normal_link_rel * np.linalg.norm(fp[rows], axis=1)
            adj[side, rows[near]] = line[ii.reshape(len(rows), k)[near]]
    n_side = np.full((2, f, 3), np.nan)
    for side in range(2):
        v = adj[side].mean(axis=1) - fp  # NaN rows (no line within reach) stay NaN
        c = cross_rows(tangent, v)
        nc = np.linalg.norm(c, axis=1)
        # the direction to the other line must leave the own line (not run along it)
        ok = np.isfinite(nc) & (nc > 0.2 * np.linalg.norm(v, axis=1))
        n_side[side, ok] = c[ok] / nc[ok, None]
    has = np.isfinite(n_side[:, :, 0])
    both = has[0] & has[1]
    agree = np.ones(f, bool)
    agree[both] = (np.abs(np.sum(n_side[0, both] * n_side[1, both], axis=1))
                   >= np.cos(np.radians(s.normal_max_disagreement_deg)))
    usable = both & agree
    patch = np.concatenate([win, adj[0], adj[1]], axis=1)
    normal = _pca(patch)[:, :, 0]
    return normal, usable


def _empty() -> Features:
    return Features(np.zeros((0, 3)), np.zeros(0, int), np.zeros((0, 3)), np.zeros(0))


def _basis(axis: np.ndarray) -> np.ndarray:
    """(f, 3, 3) orthonormal bases [a n m] with n = [0, -a3, a2] normalised (eq. 3), m = n x a."""
    a = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    n = np.column_stack([np.zeros(len(a)), -a[:, 2], a[:, 1]])
    small = np.linalg.norm(n, axis=1) < 1e-6  # a along x: eq. 3 degenerates, take any normal
    n[small] = np.array([0.0, 1.0, 0.0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    m = np.cross(n, a)
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    return np.stack([a, n, m], axis=2)


def feature_information(f: Features, s: FeatureSettings | None = None) -> np.ndarray:
    """(3, 3) summed information sum_j R_j^-1 of the features (eqs. 8, 13, 14), frame of ``f``."""
    s = s or FeatureSettings()
    if len(f) == 0:
        return np.zeros((3, 3))
    bad = ~(np.isfinite(f.axis).all(axis=1) & np.isfinite(f.range_m) & (f.range_m > 0)
            & (np.linalg.norm(np.nan_to_num(f.axis), axis=1) > 1e-9))
    if bad.any():
        raise ValueError(f"{int(bad.sum())} of {len(f)} features have a non-finite or zero axis "
                         "or a range that is not positive")
    V = _basis(f.axis)
    surf = f.kind == SURFACE
    lam = np.where(surf[:, None], [s.a_u, s.b_u, s.b_u], [s.a_e, s.b_e, s.b_e]) * f.range_m[:, None]
    info = np.einsum("fij,fj,fkj->fik", V, 1.0 / lam, V)
    return info.sum(axis=0)


def feature_covariance(f: Features, s: FeatureSettings | None = None) -> np.ndarray:
    """(3, 3) R_L of eq. (14) (m^2 before calibration), in the frame of ``f``; inf when the
    features do not constrain every direction."""
    info = feature_information(f, s)
    w = np.linalg.eigvalsh(info)
    if w[0] <= 1e-12 * max(w[-1], 1e-300):
        return np.full((3, 3), np.inf)
    return np.linalg.inv(info)


__all__ = ["FeatureSettings", "Features", "SURFACE", "EDGE", "extract_features", "rings_of",
           "feature_information", "feature_covariance"]
