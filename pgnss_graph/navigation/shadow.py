"""City-model positioning by shadow matching: where can the receiver be, given what it tracks?

When the predicted position is too uncertain for a ray cast from it to mean anything (a
start-up in a canyon, where the first snapshot fix is 20-30 m off), the city model can still
say where the receiver is *consistent* with its measurements. Candidate antenna positions on a
grid around the prediction (street level: candidates inside a building are impossible) are
scored by the negative log-likelihood of the epoch's signals given the lines of sight the
model predicts from there:

- a predicted-LOS signal: its clock-free pseudorange residual is zero-mean noise (sigma of its
  weight model; a Cauchy tail for what the model got wrong) and its C/N0 sits on the LOS
  envelope (deficit ~ N(0, 3 dB));
- a predicted-NLOS signal: its residual is a positive excess path, uniform up to
  ``max_excess_m`` (a negative residual beyond the noise is inconsistent), and its C/N0 is
  weaker (deficit ~ N(10, 6 dB));
- the prediction itself, a Gaussian prior of the given sigma.

Receiver clocks are the median residual of each constellation's predicted-LOS signals. The
posterior over the candidates gives the most likely position (a linearisation point for the
estimators, never a factor: it reuses the same pseudoranges) and, weighted, the share of
candidates from which each line of sight is blocked: a robust NLOS decision (Groves' shadow
matching, with pseudorange consistency as in his "intelligent urban positioning").

Written by hand: no maintained library does shadow matching; the ray casting is Open3D's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..citymodel.footprints import Footprint
from ..frames import EnuFrame
from ..gnss.constants import C_M_S
from ..gnss.epochs import GnssEpoch
from ..gnss.geometry import geometric_range_m


@dataclass
class ShadowFix:
    """Posterior over candidate antenna positions.

    Attributes
    ----------
    antenna_enu_m : (3,) the most likely candidate;  sigma_h_m : posterior horizontal spread
    candidates_enu_m : (m, 3);  weights : (m,) posterior (sum 1)
    blocked_share : (n,) posterior share of candidates from which each line of sight is blocked
    """

    antenna_enu_m: np.ndarray
    sigma_h_m: float
    candidates_enu_m: np.ndarray
    weights: np.ndarray
    blocked_share: np.ndarray


class ShadowMatching:
    """Shadow matching against a city model (see the module docstring).

    Parameters
    ----------
    visibility : ``citymodel.visibility.CityVisibility`` of the model
    footprints : the model's footprints (ENU) for the street-level constraint and ground height
    antenna_height_m : antenna above the ground at the candidates (a car's roof antenna ~2 m)
    """

    def __init__(self, visibility, footprints: list[Footprint], frame: EnuFrame, antenna_height_m: float = 2.0,
                 spacing_m: float = 2.0, max_candidates: int = 2500, max_excess_m: float = 150.0) -> None:
        import shapely

        self.visibility = visibility
        self.frame = frame
        self.spacing_m = spacing_m
        self.max_candidates = max_candidates
        self.max_excess_m = max_excess_m
        self.antenna_height_m = antenna_height_m
        polys = [shapely.Polygon(fp.xy_m) for fp in footprints]
        self._union = shapely.union_all([p if p.is_valid else p.buffer(0) for p in polys]) if polys else None
        if self._union is not None:
            shapely.prepare(self._union)
        self._cent = np.array([fp.xy_m.mean(axis=0) for fp in footprints]) if footprints else np.zeros((0, 2))
        self._base = np.array([fp.base_m for fp in footprints]) if footprints else np.zeros(0)

    def ground_height_m(self, xy: np.ndarray) -> float:
        """Ground height near ``xy`` (ENU): the median base of the nearest footprints."""
        if self._base.size == 0:
            return 0.0
        d = np.linalg.norm(self._cent - np.asarray(xy)[:2], axis=1)
        near = np.argsort(d)[:8]
        return float(np.median(self._base[near]))

    def candidates(self, centre_enu_m: np.ndarray, radius_m: float) -> np.ndarray:
        """(m, 3) street-level candidates on a grid within ``radius_m`` of the centre."""
        import shapely

        c = np.asarray(centre_enu_m, float)
        step = max(self.spacing_m, radius_m * np.sqrt(np.pi / self.max_candidates))
        g = np.arange(-radius_m, radius_m + 1e-9, step)
        gx, gy = np.meshgrid(g, g)
        keep = gx ** 2 + gy ** 2 <= radius_m ** 2
        xy = np.column_stack([gx[keep] + c[0], gy[keep] + c[1]])
        if self._union is not None and len(xy):
            xy = xy[~shapely.contains_xy(self._union, xy[:, 0], xy[:, 1])]
        z = self.ground_height_m(c) + self.antenna_height_m
        return np.column_stack([xy, np.full(len(xy), z)])

    def locate(self, ep: GnssEpoch, centre_enu_m: np.ndarray, sigma_h_m: float, deficit_db: np.ndarray,
               radius_sigmas: float = 2.5, max_radius_m: float = 60.0) -> ShadowFix | None:
        """Posterior over candidates within ``radius_sigmas`` sigma of the centre (None when no
        candidate or fewer than 4 signals)."""
        if ep.n < 4:
            return None
        cand = self.candidates(centre_enu_m, float(min(radius_sigmas * sigma_h_m, max_radius_m)))
        if len(cand) == 0:
            return None
        cost, blocked = self.cost(ep, cand, deficit_db)
        c = np.asarray(centre_enu_m, float)
        cost = cost + 0.5 * np.sum((cand[:, :2] - c[:2]) ** 2, axis=1) / sigma_h_m ** 2
        w = np.exp(-(cost - cost.min()))
        w /= w.sum()
        best = int(np.argmin(cost))
        mean = w @ cand[:, :2]
        spread = float(np.sqrt(max(w @ np.sum((cand[:, :2] - mean) ** 2, axis=1) / 2.0, 0.0)))
        return ShadowFix(cand[best].copy(), max(spread, 0.5 * self.spacing_m), cand, w, w @ blocked)

    def cost(self, ep: GnssEpoch, cand_enu_m: np.ndarray, deficit_db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(m,) negative log-likelihood of each candidate and (m, n) the model's blocked flags."""
        m, n = len(cand_enu_m), ep.n
        ant = self.frame.to_ecef(cand_enu_m)
        sat = np.broadcast_to(ep.sat_pos_ecef_m, (m, n, 3))
        rng, _ = geometric_range_m(sat, ant[:, None, :])
        d = (sat - ant[:, None, :]) @ self.frame.R_enu_ecef.T
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        blocked = self.visibility.blocked(np.repeat(cand_enu_m, n, axis=0), d.reshape(-1, 3)).reshape(m, n)
        y = ep.sd_m if ep.sd_m is not None and np.isfinite(ep.sd_m).sum() >= 4 else ep.pr_m
        sig = ep.sd_sigma_m if y is ep.sd_m else ep.pr_sigma_m
        ok = np.isfinite(y)
        r = y[None, :] - rng + C_M_S * ep.sat_clk_s[None, :]
        los = ~blocked & ok[None, :]
        e = np.zeros_like(r)
        for s in np.unique(ep.system):
            col = (ep.system == s) & ok
            if not col.any():
                continue
            rs = np.where(los[:, col], r[:, col], np.nan)
            clk = np.nanmedian(np.where(los[:, col].any(axis=1, keepdims=True), rs, r[:, col]), axis=1)
            e[:, col] = r[:, col] - clk[:, None]
        z = e / sig[None, :]
        k = 3.0
        los_pr = np.log(1.0 + (z / k) ** 2) * k * k / 2.0 + np.log(sig * np.sqrt(2 * np.pi))[None, :]
        neg = np.minimum(z + 2.0, 0.0)
        nlos_pr = np.log(self.max_excess_m) + 0.5 * neg ** 2
        dfc = np.where(np.isfinite(deficit_db), deficit_db, 0.0)[None, :]
        los_cn = 0.5 * (dfc / 3.0) ** 2
        nlos_cn = 0.5 * ((dfc - 10.0) / 6.0) ** 2 + np.log(2.0)
        cost = np.where(blocked, nlos_pr + nlos_cn, los_pr + los_cn)
        return np.sum(np.where(ok[None, :], cost, 0.0), axis=1), blocked


__all__ = ["ShadowMatching", "ShadowFix"]
