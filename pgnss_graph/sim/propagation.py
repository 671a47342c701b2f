"""Signal propagation in the simulator's true world, by received power (DESIGN 12).

Every path a satellite's signal can take to the antenna, each with its excess delay and its
complex amplitude at the antenna output (relative to a clear zenith line of sight):

* **Line of sight**, with knife-edge diffraction at roof edges: a clear ray that grazes an edge
  loses up to 6 dB, a blocked one just below an edge still arrives, weaker (ITU-R P.526 single
  knife edge, J(v), v = theta sqrt(2 d / lambda) for a plane wave, theta the angle between the
  ray and the edge as seen from the antenna, d the distance to the edge), with the small extra
  path d theta^2 / 2.
* **Specular single and double reflections** off every facade within range, found by the
  mirror-image method (antenna mirrored in the last wall, then in the first; the unfolded path is
  a straight line from the image towards the satellite), each leg ray cast against the true
  world and the moving vehicles. The amplitude is the product of the walls' Fresnel
  coefficients for a right-hand circularly polarised wave (co- and cross-polar parts,
  Gamma_RR = (Gamma_par + Gamma_perp) / 2, Gamma_RL = (Gamma_par - Gamma_perp) / 2, the
  complex permittivity of glass, concrete or metal at L1), a Rayleigh roughness factor and the
  antenna's gain for each hand: the RHCP pattern of the C/N0 model and a cross-polar
  discrimination that falls from the zenith to the horizon.
* **Diffuse scattering** off what no facade model explains (a persistent share of blocked
  signals, as before).

Written without the correction code (``citymodel.reflection``, ``perception``): the simulator
shares only geometric primitives with the estimators (ray casting, wall rectangles, frames), so
a correction that assumes "the shortest single reflection" is judged against signals that do not
obey it. Materials are drawn per building from the scenario's seed.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Callable

import numpy as np

from ..citymodel.mesh import Walls

# Complex relative permittivity at 1.575 GHz: ITU-R P.2040-1 Table 3 (eta' = a f^b,
# sigma = c f^d S/m, eta'' = 17.98 sigma / f), f in GHz; a metal is a perfect conductor.
_F_GHZ = 1.57542


def _itu_eta(a: float, b: float, c: float, d: float) -> complex:
    return complex(a * _F_GHZ ** b, -17.98 * c * _F_GHZ ** d / _F_GHZ)


class Material(IntEnum):
    GLASS = 0
    CONCRETE = 1
    METAL = 2


ETA = {Material.GLASS: _itu_eta(6.31, 0.0, 0.0036, 1.3394),
       Material.CONCRETE: _itu_eta(5.24, 0.0, 0.0462, 0.7822),
       Material.METAL: complex(1.0, -1.0e7)}
ROUGHNESS_M = {Material.GLASS: 0.002, Material.CONCRETE: 0.02, Material.METAL: 0.005}


class PathKind(IntEnum):
    LOS = 0          # line of sight, clear (possibly grazing an edge)
    DIFFRACTED = 1   # line of sight blocked; arrives bent over a roof edge
    REFLECTED = 2    # one specular bounce
    REFLECTED2 = 3   # two specular bounces
    DIFFUSE = 4      # scattered by what no facade explains


PATH_NAMES = {PathKind.LOS: "los", PathKind.DIFFRACTED: "diffracted", PathKind.REFLECTED: "reflected",
              PathKind.REFLECTED2: "reflected2", PathKind.DIFFUSE: "diffuse"}


def fresnel_rhcp(cos_inc: np.ndarray, eta: np.ndarray | complex) -> tuple[np.ndarray, np.ndarray]:
    """Co- and cross-polar reflection coefficients of a right-hand circular wave on a plane.

    Parameters
    ----------
    cos_inc : (n,) cosine of the incidence angle from the surface normal, in [0, 1]
    eta : complex relative permittivity (scalar or (n,)); |eta| > 1e6 means a perfect conductor

    Returns
    -------
    gamma_rr, gamma_rl : (n,) complex; the reflected wave's right-hand (co-polar) and left-hand
        (cross-polar) amplitudes. At normal incidence all of it is cross-polar; at grazing
        incidence all co-polar; a perfect conductor turns it wholly cross-polar.
    """
    c = np.clip(np.asarray(cos_inc, float), 0.0, 1.0)
    eta = np.broadcast_to(np.asarray(eta, complex), c.shape)
    pec = np.abs(eta) > 1e6
    sin2 = 1.0 - c ** 2
    root = np.sqrt(np.where(pec, 2.0, eta) - sin2)
    perp = np.where(pec, -1.0, (c - root) / (c + root))
    par = np.where(pec, 1.0, (eta * c - root) / (eta * c + root))
    return (par + perp) / 2.0, (par - perp) / 2.0


def knife_edge_loss_db(v: np.ndarray) -> np.ndarray:
    """ITU-R P.526 single knife-edge loss J(v) (dB, >= 0); 0 where v <= -0.78."""
    v = np.asarray(v, float)
    j = 6.9 + 20.0 * np.log10(np.sqrt((v - 0.1) ** 2 + 1.0) + v - 0.1)
    return np.where(v > -0.78, np.maximum(j, 0.0), 0.0)


@dataclass(frozen=True)
class Antenna:
    """Gain pattern of a right-hand circularly polarised patch antenna.

    ``rhcp_db(el) = -horizon_drop_db (1 - sin el)`` (the C/N0 model's elevation dependence, 0 dB
    at the zenith); the left-hand gain is lower by the cross-polar discrimination,
    ``xpd_zenith_db sin el + xpd_horizon_db (1 - sin el)``.
    """

    horizon_drop_db: float
    xpd_zenith_db: float = 20.0
    xpd_horizon_db: float = 3.0

    def amplitudes(self, el_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) voltage gains of the right- and left-hand ports for arrivals at elevation el."""
        s = np.sin(np.clip(np.asarray(el_rad, float), 0.0, np.pi / 2))
        g_r_db = -self.horizon_drop_db * (1.0 - s)
        g_l_db = g_r_db - (self.xpd_zenith_db * s + self.xpd_horizon_db * (1.0 - s))
        return 10 ** (g_r_db / 20.0), 10 ** (g_l_db / 20.0)


@dataclass
class Paths:
    """Candidate paths of one epoch, long form.

    Attributes
    ----------
    sat : (m,) index into the epoch's satellites
    kind : (m,) :class:`PathKind`
    excess_m : (m,) path length minus the geometric range (>= 0)
    amp : (m,) complex amplitude at the antenna output, relative to a clear zenith LOS (the
        carrier phase of the excess is not included: the receiver model adds it)
    key : (m,) identity of the path across epochs (kind, first wall, last wall) as one integer
    """

    sat: np.ndarray
    kind: np.ndarray
    excess_m: np.ndarray
    amp: np.ndarray
    key: np.ndarray

    @staticmethod
    def concat(parts: list["Paths"]) -> "Paths":
        parts = [p for p in parts if p.sat.size]
        if not parts:
            z = np.zeros(0)
            return Paths(z.astype(int), z.astype(int), z, z.astype(complex), z.astype(np.int64))
        return Paths(*(np.concatenate([getattr(p, f) for p in parts])
                       for f in ("sat", "kind", "excess_m", "amp", "key")))


def path_key(kind: int | np.ndarray, wall_a: int | np.ndarray = -1, wall_b: int | np.ndarray = -1) -> np.ndarray:
    """One integer per path identity (kind, first wall, last wall); walls -1 when none."""
    return (np.asarray(kind, np.int64) * 1_000_003 + (np.asarray(wall_a, np.int64) + 1)) * 1_000_003 \
        + (np.asarray(wall_b, np.int64) + 1)


FreeFn = Callable[[np.ndarray, np.ndarray, np.ndarray | float], np.ndarray]
HitFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class FacadeReflector:
    """Specular single and double reflections off vertical facades (mirror-image method).

    Parameters
    ----------
    walls : the true world's wall rectangles (ENU metres, outward normals)
    material : (n_walls,) :class:`Material` of each wall
    max_single_m, max_double_m : walls farther than this from the antenna (2-D, to the segment)
        are not considered for one / two bounces
    """

    def __init__(self, walls: Walls, material: np.ndarray, max_single_m: float, max_double_m: float) -> None:
        self.w = walls
        self.q = np.column_stack([walls.p0, walls.z0])  # a point on each wall plane
        self.n = walls.normal
        self.d2 = walls.p1 - walls.p0
        self.len = np.linalg.norm(self.d2, axis=1)
        self.u2 = self.d2 / np.maximum(self.len, 1e-9)[:, None]
        self.eta = np.array([ETA[Material(int(m))] for m in material], complex)
        self.rough = np.array([ROUGHNESS_M[Material(int(m))] for m in material], float)
        self.max_single_m, self.max_double_m = max_single_m, max_double_m

    def _near(self, a: np.ndarray, r: float) -> np.ndarray:
        t = np.clip(np.einsum("ij,ij->i", a[None, :2] - self.w.p0, self.u2), 0.0, self.len)
        dist = np.linalg.norm(self.w.p0 + t[:, None] * self.u2 - a[None, :2], axis=1)
        front = np.einsum("ij,ij->i", a[None, :] - self.q, self.n) > 0.2
        return np.nonzero((dist < r) & front)[0]

    def _inside(self, p: np.ndarray, w: np.ndarray) -> np.ndarray:
        along = np.einsum("ij,ij->i", p[:, :2] - self.w.p0[w], self.u2[w])
        return (along >= 0) & (along <= self.len[w]) & (p[:, 2] >= self.w.z0[w]) & (p[:, 2] <= self.w.z1[w])

    def _coefficient(self, s: np.ndarray, w: np.ndarray, lam_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Co/cross-polar amplitude of a bounce of direction s (k, 3) on walls w, with roughness."""
        c = np.abs(np.einsum("ij,ij->i", s, self.n[w]))
        rr, rl = fresnel_rhcp(c, self.eta[w])
        rough = np.exp(-8.0 * (np.pi * self.rough[w] * c / lam_m) ** 2)
        return rr * rough, rl * rough

    def paths(self, a: np.ndarray, s: np.ndarray, el: np.ndarray, lam_m: np.ndarray, antenna: Antenna,
              free: FreeFn) -> Paths:
        """Every valid single and double reflection of satellites s (n, 3) (unit, ENU) seen
        from antenna a (3,), with their excess (m) and amplitude. ``free(origins, dirs, t_far)``
        says which rays meet nothing solid before t_far."""
        g_r, g_l = antenna.amplitudes(el)
        out = [self.single(a, s, lam_m, free, g_r, g_l)]
        if self.max_double_m > 0:
            out.append(self._double(a, s, lam_m, free, g_r, g_l))
        return Paths.concat(out)

    def single(self, a: np.ndarray, s: np.ndarray, lam_m: np.ndarray, free: FreeFn, g_r: np.ndarray,
               g_l: np.ndarray) -> Paths:
        """Valid single reflections (see :meth:`paths`); g_r, g_l: (n,) antenna port gains."""
        wi = self._near(a, self.max_single_m)
        if wi.size == 0 or len(s) == 0:
            return Paths.concat([])
        alpha = np.einsum("ij,ij->i", a[None, :] - self.q[wi], self.n[wi])
        cos_sn = s @ self.n[wi].T  # (n_sat, n_wall)
        si, k = np.nonzero(cos_sn > 1e-3)
        w = wi[k]
        image = a[None, :] - 2.0 * alpha[k, None] * self.n[w]
        p = image + (alpha[k] / cos_sn[si, k])[:, None] * s[si]
        ok = self._inside(p, w)
        si, w, p, exc = si[ok], w[ok], p[ok], 2.0 * alpha[k][ok] * cos_sn[si, k][ok]
        if si.size == 0:
            return Paths.concat([])
        to_a = a[None, :] - p
        d_a = np.linalg.norm(to_a, axis=1)
        to_a /= d_a[:, None]
        start = p + 0.05 * to_a
        ok = free(start, s[si], np.inf)
        ok &= free(start, to_a, d_a - 0.1)
        si, w, exc = si[ok], w[ok], exc[ok]
        rr, rl = self._coefficient(s[si], w, lam_m[si])
        amp = rr * g_r[si] + rl * g_l[si]
        return Paths(si, np.full(si.size, int(PathKind.REFLECTED)), exc, amp, path_key(PathKind.REFLECTED, w))

    def _double(self, a, s, lam_m, free, g_r, g_l) -> Paths:
        """Satellite -> wall j (first bounce) -> wall i (last bounce) -> antenna.

        Both walls are taken among those facing the antenna (``_near``): facing facades across a
        street, the common case; a first bounce on a wall the antenna sees from behind (around a
        corner) is left out."""
        wi = self._near(a, self.max_double_m)
        if wi.size < 2 or len(s) == 0:
            return Paths.concat([])
        alpha_i = np.einsum("ij,ij->i", a[None, :] - self.q[wi], self.n[wi])
        a1 = a[None, :] - 2.0 * alpha_i[:, None] * self.n[wi]  # antenna mirrored in wall i
        # Wall j: the image a1 in front of it (the middle leg runs in front of both walls).
        beta = np.einsum("ijk,jk->ij", a1[:, None, :] - self.q[wi][None, :, :], self.n[wi])  # (i, j)
        ii, jj = np.nonzero((beta > 0.2) & (wi[:, None] != wi[None, :]))
        if ii.size == 0:
            return Paths.concat([])
        wa, wb = wi[jj], wi[ii]  # first, last wall
        a2 = a1[ii] - 2.0 * beta[ii, jj][:, None] * self.n[wa]
        cos_sn = s @ self.n[wa].T  # (n_sat, n_pair): the satellite in front of the first wall
        si, k = np.nonzero(cos_sn > 1e-3)
        wa_k, wb_k = wa[k], wb[k]
        p2 = a2[k] + (beta[ii, jj][k] / cos_sn[si, k])[:, None] * s[si]
        ok = self._inside(p2, wa_k)
        si, k, wa_k, wb_k, p2 = si[ok], k[ok], wa_k[ok], wb_k[ok], p2[ok]
        if si.size == 0:
            return Paths.concat([])
        a1k = a1[ii[k]]
        den = np.einsum("ij,ij->i", a1k - p2, self.n[wb_k])
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.einsum("ij,ij->i", self.q[wb_k] - p2, self.n[wb_k]) / den
        p1 = p2 + u[:, None] * (a1k - p2)
        ok = (u > 0) & (u < 1) & self._inside(p1, wb_k)
        si, k, wa_k, wb_k, p1, p2 = si[ok], k[ok], wa_k[ok], wb_k[ok], p1[ok], p2[ok]
        if si.size == 0:
            return Paths.concat([])
        mid = p1 - p2
        d_mid = np.linalg.norm(mid, axis=1)
        mid /= d_mid[:, None]
        to_a = a[None, :] - p1
        d_a = np.linalg.norm(to_a, axis=1)
        to_a /= d_a[:, None]
        ok = free(p2 + 0.05 * self.n[wa_k], s[si], np.inf)
        ok &= free(p2 + 0.05 * mid, mid, d_mid - 0.1)
        ok &= free(p1 + 0.05 * to_a, to_a, d_a - 0.1)
        si, wa_k, wb_k, k = si[ok], wa_k[ok], wb_k[ok], k[ok]
        exc = np.einsum("ij,ij->i", a[None, :] - a2[k], s[si])
        # Polarisation through both bounces: R->R and L->L by the co-polar, R<->L by the cross.
        rr1, rl1 = self._coefficient(s[si], wa_k, lam_m[si])
        rr2, rl2 = self._coefficient(s[si], wb_k, lam_m[si])
        a_r, a_l = rr1 * rr2 + rl1 * rl2, rr1 * rl2 + rl1 * rr2
        amp = a_r * g_r[si] + a_l * g_l[si]
        return Paths(si, np.full(si.size, int(PathKind.REFLECTED2)), exc, amp,
                     path_key(PathKind.REFLECTED2, wa_k, wb_k))


# Elevation steps (deg) probed above a blocked ray / below a clear one for the nearest roof edge.
_UP_DEG = np.array([0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0])
_DOWN_DEG = np.array([0.25, 0.5, 1.0, 2.0, 3.0])


def _tilt(s: np.ndarray, d_el_rad: float) -> np.ndarray:
    """Directions s (n, 3) with their elevation changed by d_el (azimuth kept), unit."""
    h = np.linalg.norm(s[:, :2], axis=1)
    el = np.arctan2(s[:, 2], h) + d_el_rad
    az_xy = s[:, :2] / np.maximum(h, 1e-12)[:, None]
    return np.column_stack([az_xy * np.cos(el)[:, None], np.sin(el)])


def line_of_sight(a: np.ndarray, s: np.ndarray, el: np.ndarray, lam_m: np.ndarray, antenna: Antenna,
                  hit: HitFn) -> tuple[Paths, np.ndarray]:
    """The direct path of each satellite with roof-edge diffraction.

    Parameters
    ----------
    a : (3,) antenna, ENU metres;  s : (n, 3) unit directions to the satellites;  el : (n,) rad
    hit : ``hit(origins, dirs)`` -> (n,) distance to the first solid hit (inf: none)

    Returns
    -------
    paths : one path per satellite that arrives directly or diffracted (blocked rays with no
        edge within the probed 8 deg, or a loss beyond 40 dB, have none)
    blocked : (n,) whether the geometric line of sight is blocked
    """
    n = len(s)
    o = np.repeat(a[None, :], n, axis=0)
    t0 = hit(o, s)
    blocked = np.isfinite(t0)
    g_r, _ = antenna.amplitudes(el)
    loss_db = np.zeros(n)
    extra_m = np.zeros(n)
    arrives = ~blocked
    # Blocked: the smallest probed elevation rise that clears the ray bounds the edge angle.
    todo = np.nonzero(blocked)[0]
    d_edge = t0.copy()
    for step in _UP_DEG:
        if todo.size == 0:
            break
        clear = ~np.isfinite(hit(o[todo], _tilt(s[todo], np.deg2rad(step))))
        k = todo[clear]
        theta = np.deg2rad(step)
        v = theta * np.sqrt(2.0 * d_edge[k] / lam_m[k])
        loss_db[k] = knife_edge_loss_db(v)
        extra_m[k] = 0.5 * d_edge[k] * theta ** 2
        arrives[k] = True
        todo = todo[~clear]
    # Clear: an edge just below the ray (within the first Fresnel zone) takes up to 6 dB.
    todo = np.nonzero(~blocked)[0]
    for step in _DOWN_DEG:
        if todo.size == 0:
            break
        t = hit(o[todo], _tilt(s[todo], -np.deg2rad(step)))
        got = np.isfinite(t)
        k = todo[got]
        v = -np.deg2rad(step) * np.sqrt(2.0 * t[got] / lam_m[k])
        loss_db[k] = knife_edge_loss_db(v)
        todo = todo[~got]
    arrives &= loss_db < 40.0
    k = np.nonzero(arrives)[0]
    kind = np.where(blocked[k], int(PathKind.DIFFRACTED), int(PathKind.LOS))
    amp = (g_r[k] * 10 ** (-loss_db[k] / 20.0)).astype(complex)
    return Paths(k, kind, extra_m[k], amp, path_key(kind)), blocked
