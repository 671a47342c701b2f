"""Surface and edge features of a LiDAR scan, and the position covariance they imply.

Shetty & Gao eqs. (2)-(14), with the relations of DESIGN 5:

- curvature per point along its ring (eq. 2, the LOAM form): c_i = ||sum_{j in S}(X_i - X_j)||
  / (|S| ||X_i||) over ``half_window`` neighbours on each side;
- each ring split into 4 azimuth sectors; in each, the lowest-curvature points are surfaces and
  the highest are edges; the neighbours of a chosen point are suppressed; points next to a range
  discontinuity (occlusion boundaries, stray returns) are never chosen;
- surface j: normal u_j from its 9 nearest neighbours; basis V = [u n m] (eqs. 3-6); covariance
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

SURFACE, EDGE = 0, 1


class FeatureSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    half_window: int = 5
    n_surface_per_sector: int = 4
    n_edge_per_sector: int = 2
    surface_max_curvature: float = 0.005
    edge_min_curvature: float = 0.05
    max_range_jump: float = 0.1  # relative range jump to a neighbour that marks a discontinuity
    edge_link_m: float = 1.0
    min_range_m: float = 2.0
    max_range_m: float = 80.0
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


def rings_of(points: np.ndarray, ring: np.ndarray | None = None) -> np.ndarray:
    """(n,) ring (scan line) index per point: the ``ring`` field when there is one; else from
    azimuth wrap-arounds in the point order (KITTI-style storage); else 0.5 deg elevation bins."""
    if ring is not None:
        return np.asarray(ring, np.int64)
    az = np.arctan2(points[:, 1], points[:, 0])
    wraps = np.nonzero(np.diff(az) > np.pi)[0]
    if 16 <= wraps.size <= 256:
        r = np.zeros(len(points), np.int64)
        r[wraps + 1] = 1
        return np.cumsum(r)
    el = np.degrees(np.arctan2(points[:, 2], np.hypot(points[:, 0], points[:, 1])))
    return np.round(el / 0.5).astype(np.int64)


def extract_features(points: np.ndarray, ring: np.ndarray | None = None,
                     s: FeatureSettings | None = None) -> Features:
    """Surface and edge features of a scan (LiDAR frame, (n, 3) metres)."""
    s = s or FeatureSettings()
    p = np.asarray(points, float)
    ok = np.isfinite(p).all(axis=1)
    r_all = rings_of(np.where(ok[:, None], p, 0.0), ring)
    p, r_all = p[ok], r_all[ok]
    rng = np.linalg.norm(p, axis=1)
    keep = (rng >= s.min_range_m) & (rng <= s.max_range_m)
    p, r_all, rng = p[keep], r_all[keep], rng[keep]
    if len(p) < 50:
        return _empty()
    w = s.half_window
    sel_pts, sel_kind, sel_ring = [], [], []
    edge_cand = {}
    for rr in np.unique(r_all):
        idx = np.nonzero(r_all == rr)[0]
        if idx.size < 4 * (2 * w + 1):
            continue
        az = np.arctan2(p[idx, 1], p[idx, 0])
        idx = idx[np.argsort(az, kind="stable")]
        az = np.sort(az)
        x = p[idx]
        d = rng[idx]
        n = len(idx)
        # sum over the window minus the point itself, by cumulative sums
        cs = np.vstack([np.zeros((1, 3)), np.cumsum(x, axis=0)])
        i = np.arange(w, n - w)
        win = cs[i + w + 1] - cs[i - w]
        curv = np.full(n, np.nan)
        curv[i] = np.linalg.norm(2 * w * x[i] - (win - x[i]), axis=1) / (2 * w * d[i])
        jump = np.abs(np.diff(d)) > s.max_range_jump * np.minimum(d[1:], d[:-1])
        # a discontinuity between any two consecutive points of the window [i - w, i + w]
        cj = np.concatenate([[0], np.cumsum(jump)])
        ii = np.arange(n)
        bad = (cj[np.minimum(ii + w, n - 1)] - cj[np.maximum(ii - w, 0)]) > 0
        valid = np.isfinite(curv) & ~bad
        edge_cand[int(rr)] = x[valid & (curv > s.edge_min_curvature)]
        sector = np.minimum(((az + np.pi) / (2 * np.pi) * 4).astype(int), 3)
        taken = np.zeros(n, bool)
        for sec in range(4):
            m = np.nonzero(valid & (sector == sec))[0]
            if m.size == 0:
                continue
            order = m[np.argsort(curv[m])]
            for kind, cand, limit in ((EDGE, order[::-1], s.n_edge_per_sector),
                                      (SURFACE, order, s.n_surface_per_sector)):
                got = 0
                for q in cand:
                    if got >= limit:
                        break
                    if kind == EDGE and curv[q] <= s.edge_min_curvature:
                        break
                    if kind == SURFACE and curv[q] >= s.surface_max_curvature:
                        break
                    if taken[q]:
                        continue
                    sel_pts.append(x[q])
                    sel_kind.append(kind)
                    sel_ring.append(int(rr))
                    taken[max(0, q - w):q + w + 1] = True
                    got += 1
    if not sel_pts:
        return _empty()
    fp = np.array(sel_pts)
    kind = np.array(sel_kind)
    fr = np.array(sel_ring)
    axis = np.zeros_like(fp)
    good = np.ones(len(fp), bool)
    # surface normals from the 9 nearest neighbours in the whole scan
    su = np.nonzero(kind == SURFACE)[0]
    if su.size:
        tree = cKDTree(p)
        _, nb = tree.query(fp[su], k=9)
        q = p[nb] - p[nb].mean(axis=1, keepdims=True)
        cov = np.einsum("nki,nkj->nij", q, q)
        _, vecs = np.linalg.eigh(cov)
        axis[su] = vecs[:, :, 0]
    # edge directions from the nearest edge candidates in the rings above and below
    trees = {rr: cKDTree(c) for rr, c in edge_cand.items() if len(c)}
    for j in np.nonzero(kind == EDGE)[0]:
        ends = []
        for dr in (1, -1):
            t = trees.get(int(fr[j]) + dr)
            if t is None:
                continue
            dist, ii = t.query(fp[j])
            if dist <= s.edge_link_m:
                ends.append(edge_cand[int(fr[j]) + dr][ii])
        if len(ends) == 2:
            v = ends[0] - ends[1]
        elif len(ends) == 1:
            v = ends[0] - fp[j]
        else:
            good[j] = False
            continue
        nv = np.linalg.norm(v)
        if nv < 1e-6:
            good[j] = False
            continue
        axis[j] = v / nv
    out = Features(fp, kind, axis, np.linalg.norm(fp, axis=1))
    return out.subset(good)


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
