"""How well a scan constrains its own registration: point-to-plane information and degeneracy.

ICP of any flavour can fix a pose only along the directions the scene's surfaces face: between two
parallel walls with a flat road (a corridor) nothing fixes the motion along the road, on an open
square nothing fixes the horizontal motion or the heading. For points p_i (LiDAR frame) on local
planes with unit normals n_i, a right perturbation xi = [omega, v] of the pose (Pose3 tangent,
rotation first) moves the point-to-plane residual by J_i xi with

    J_i = [(p_i x n_i)^T, n_i^T]          (Censi 2007; Zhang, Kaess & Singh, ICRA 2016)

and the Gauss-Newton information of the registration is sum J_i^T J_i / sigma^2. Its small
eigenvalues are the directions the registration does not know.

Why computed here rather than read from KISS-ICP: KISS-ICP does not expose the information of
its final iteration, and it registers point to point, whose information (each correspondence
constrains all three translations) is blind to exactly this degeneracy. The scan's own planes are
what any registration against a map of similar scans can use, so the information is computed
from them: normals by PCA of the nearest points of the finely voxelised frame, at the sparse
points KISS-ICP registered. Cost on the built-in canyon: about 4 ms a frame (a k-d tree of
scipy, one batched 3x3 eigen-decomposition).

The information is kept per point (``H / n``), so its translation block has trace 1 (unit
normals): a well-spread street scene has translation eigenvalues near 1/3 each, a corridor one
near 0. Its scale as a covariance (the per-point noise and the correlation between neighbouring
points) is a setting (``OdometrySettings.information_sigma_m``), not a claim of independence.

Which directions are free (:meth:`RegistrationConstraint.weak_directions`): those whose
information is a small share of the strongest (``degenerate_below``), or is worth fewer than
``min_support`` planar points (the per-point eigenvalue times the number of planar points). The
share alone misses a sparse scene: KISS-ICP frames of the 16-beam open area reach shares of
0.05-0.25 from a few parked cars and trees (at most 12.7 points' worth), and along those
directions KISS-ICP's frame-to-frame error was 15-19 % of the motion; frames of the 16-beam and
32-beam canyons have at least 48 and 120 points' worth (errors 2-4 % of the motion), the real
KITTI scans 71-87 at shares of only 0.23-0.30. Along a free direction KISS-ICP's error is not
noise that averages out over an interval's frames but a share of the motion, the same from frame
to frame (the corridor: 100 %, it stands still), so a free direction carries no information
(``free_sigma_m``), as solution remapping treats it (Zhang, Kaess & Singh 2016).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass
class RegistrationConstraint:
    """What one scan's planes constrain.

    Attributes
    ----------
    information_6x6 : (6, 6) mean point-to-plane information per planar point, tangent order
        [rot (rad), trans (m)], LiDAR frame; translation block trace 1
    n_planar : planar points that contributed (negative: unknown)
    """

    information_6x6: np.ndarray
    n_planar: int

    @property
    def translation_eigenvalues(self) -> np.ndarray:
        """(3,) ascending eigenvalues of the translation information once the rotation is
        estimated with it (Schur complement): near 1/3 each for a well-spread scene, near 0
        along an unconstrained direction."""
        return np.linalg.eigvalsh(translation_information(self.information_6x6))

    @property
    def degeneracy(self) -> float:
        """Smallest over largest translation eigenvalue (0: a direction unconstrained, 1: isotropic)."""
        ev = self.translation_eigenvalues
        return float(max(ev[0], 0.0) / ev[-1]) if ev[-1] > 0 else 0.0

    def weak_directions(self, degenerate_below: float = 0.0, min_support: float = 0.0) -> np.ndarray:
        """(3, f) orthonormal translation directions (LiDAR frame) the scan does not constrain:
        eigenvectors of the translation information (once the rotation is estimated with it)
        below ``degenerate_below`` times the strongest, or worth fewer than ``min_support``
        planar points (eigenvalue per point times ``n_planar``; not tested when ``n_planar`` is
        negative: unknown). (3, 0) when none."""
        w, V = np.linalg.eigh(translation_information(self.information_6x6))
        if w.max() <= 0:
            return np.eye(3)  # no planar point: nothing constrained
        weak = np.zeros(3, bool)
        if degenerate_below > 0:
            weak |= w < degenerate_below * w.max()
        if min_support > 0 and self.n_planar >= 0:
            weak |= np.maximum(w, 0.0) * self.n_planar < min_support
        return V[:, weak]

    def covariance_6x6(self, sigma_m: float, max_sigma_m: float, max_sigma_rad: float,
                       degenerate_below: float = 0.0, min_support: float = 0.0,
                       free_sigma_m: float | None = None) -> np.ndarray:
        """(6, 6) covariance of the registration in [rot, trans] (LiDAR frame): sigma_m^2 times the
        inverse information, regularised so that a direction with no information gets at most
        ``max_sigma_m`` (translation) or ``max_sigma_rad`` (rotation).

        The translation directions the scan does not constrain (:meth:`weak_directions`) get
        ``free_sigma_m`` (default ``max_sigma_m``) added, as solution remapping treats them
        (Zhang et al. 2016): the noise of the normals gives a corridor's axis a small spurious
        information that would otherwise pass for a constraint.
        """
        reg = np.r_[np.full(3, (sigma_m / max_sigma_rad) ** 2), np.full(3, (sigma_m / max_sigma_m) ** 2)]
        cov = sigma_m ** 2 * np.linalg.inv(self.information_6x6 + np.diag(reg))
        weak = self.weak_directions(degenerate_below, min_support)
        if weak.shape[1]:
            free = max_sigma_m if free_sigma_m is None else free_sigma_m
            cov[3:, 3:] += free ** 2 * weak @ weak.T
        return 0.5 * (cov + cov.T)


def translation_information(H: np.ndarray) -> np.ndarray:
    """(3, 3) translation block of a [rot, trans] information once the rotation is estimated with it."""
    Hrr, Hrt, Htt = H[:3, :3], H[:3, 3:], H[3:, 3:]
    try:
        return Htt - Hrt.T @ np.linalg.solve(Hrr + 1e-12 * np.eye(3), Hrt)
    except np.linalg.LinAlgError:
        return Htt


def plane_normals(cloud: np.ndarray, query: np.ndarray, k: int = 10, max_scatter: float = 0.05,
                  max_radius_m: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals of the local planes of ``cloud`` (n, 3) at the points ``query`` (m, 3).

    The normal at a query point is the least-variance axis of its ``k`` nearest cloud points
    (within ``max_radius_m``); the point is planar when that variance is below ``max_scatter``
    of the total (trees and clutter are not) and the patch is not a line. Returns (m, 3)
    normals and a (m,) bool mask of planar points (normals of the others are zero).
    """
    cloud = np.asarray(cloud, float)
    query = np.asarray(query, float)
    m = len(query)
    normals = np.zeros((m, 3))
    if len(cloud) < k or m == 0:
        return normals, np.zeros(m, bool)
    dist, idx = cKDTree(cloud).query(query, k=k, distance_upper_bound=max_radius_m)
    full = np.isfinite(dist).all(axis=1)
    nb = cloud[np.where(np.isfinite(dist), idx, 0)[full]]  # (f, k, 3)
    c = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("fki,fkj->fij", c, c) / k
    w, v = np.linalg.eigh(cov)  # ascending
    tot = w.sum(axis=1)
    planar = (w[:, 0] < max_scatter * tot) & (w[:, 1] > 0.05 * tot) & (tot > 0)
    ok = np.zeros(m, bool)
    ok[np.flatnonzero(full)[planar]] = True
    normals[ok] = v[planar, :, 0]
    return normals, ok


def point_to_plane_information(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(6, 6) mean of J_i^T J_i, J_i = [(p_i x n_i)^T, n_i^T], over points (n, 3) with unit
    normals (n, 3); tangent order [rot, trans]. Zero for no points."""
    p = np.asarray(points, float)
    n = np.asarray(normals, float)
    if len(p) == 0:
        return np.zeros((6, 6))
    J = np.hstack([np.cross(p, n), n])
    return J.T @ J / len(p)


def scan_constraint(cloud: np.ndarray, points: np.ndarray, k: int = 10) -> RegistrationConstraint:
    """The :class:`RegistrationConstraint` of the registered ``points`` (m, 3) of a scan whose
    finely sampled points are ``cloud`` (n, 3), both in the LiDAR frame."""
    normals, ok = plane_normals(cloud, points, k)
    return RegistrationConstraint(point_to_plane_information(np.asarray(points, float)[ok], normals[ok]),
                                  int(ok.sum()))


__all__ = ["RegistrationConstraint", "translation_information", "plane_normals", "point_to_plane_information",
           "scan_constraint"]
