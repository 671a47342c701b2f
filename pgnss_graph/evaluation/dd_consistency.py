"""Does a pseudorange variance model fit real double differences? Post-fit consistency per epoch.

No ground truth is needed. Each epoch's between-receiver single differences SD_s (rover
pseudorange minus the base's correction, see ``gnss.dgnss``) are solved by weighted least
squares for the rover position and one rover-minus-base clock per constellation. With diagonal
SD variances R = R_u + R_b that is exactly the double-difference solution with its dense
covariance A R A^T (``factors.double_difference``; eliminating the clock gives the DD), and so

    T = r^T R^-1 r  ~  chi-square(n - 3 - k)        (n SDs, k constellations)

when the stated variances are right. A model has one free scale (sigma0), so the scale s^2 is
fitted on *calibration* epochs (the first part of the drive; T / s^2 then has mean 1 there) and
the model is judged on the *held-out* epochs by:

- ``mean_t_dof``: the mean of T / (s^2 dof) (1 if the scale carries over);
- ``exceed_95``: the share of epochs with T / s^2 above the chi-square 95 % quantile (0.05);
- ``ks``: the Kolmogorov-Smirnov distance of the chi-square probabilities of T / s^2 from the
  uniform (0 for a right shape; it does not care about a few gross outliers more than others);
- ``reml_per_dof``: the restricted (REML) log-likelihood of the residual contrasts per degree of
  freedom, the likelihood of the DD vector up to a constant free of R -- the score that compares
  models with different shapes (higher is better);
- ``w2_by_cn0`` / ``w2_by_el``: the mean squared standardised residual (Baarda's w, residual over
  its own post-fit sigma, over s^2) in C/N0 and elevation bins: a model whose shape is right gives
  1 in every bin; ``bin_spread`` is max/min over the bins with enough residuals.

Core maths only: the epochs come in as arrays (``analysis.dd_covariance`` reads the files).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2, kstest

from ..gnss.constants import C_M_S
from ..gnss.geometry import geometric_range_m

#: C/N0 bin edges (dB-Hz) and elevation bin edges (deg) of the binned standardised residuals
CN0_BINS_DBHZ = (0.0, 30.0, 35.0, 40.0, 45.0, 99.0)
EL_BINS_DEG = (0.0, 30.0, 45.0, 60.0, 90.0)
#: fewest residuals in a bin for it to count in ``bin_spread``
MIN_BIN_COUNT = 30


@dataclass
class SdEpoch:
    """One epoch's single differences (arrays over its n satellites).

    sd_m : (n,) rover pseudorange minus base correction (rover troposphere removed), metres
    var_m2 : (n,) stated variance R_u + R_b, m^2
    sat_pos_ecef_m : (n, 3) satellite positions at the rover's transmit time;  sat_clk_s : (n,)
    system : (n,) constellation letters;  el_rad, cn0_dbhz : (n,) the rover's
    x0_ecef_m : (3,) a start position (the snapshot fix), metres
    """

    t_s: float
    sd_m: np.ndarray
    var_m2: np.ndarray
    sat_pos_ecef_m: np.ndarray
    sat_clk_s: np.ndarray
    system: np.ndarray
    el_rad: np.ndarray
    cn0_dbhz: np.ndarray
    x0_ecef_m: np.ndarray


@dataclass
class EpochFit:
    """Post-fit statistics of one epoch (``ok`` False: too few SDs, nothing else is set)."""

    ok: bool
    t_stat: float = float("nan")
    dof: int = 0
    reml_base: float = float("nan")  #: log|R| + log|H^T R^-1 H| (scale 1)
    pos_ecef_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    w: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: (n,) standardised residuals (scale 1)
    el_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cn0_dbhz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    n_par: int = 0


def fit_epoch(ep: SdEpoch, iterations: int = 6) -> EpochFit:
    """Gauss-Newton WLS of position + one clock per constellation on the epoch's SDs."""
    ok = np.isfinite(ep.sd_m) & np.isfinite(ep.var_m2) & (ep.var_m2 > 0) & np.isfinite(ep.sat_pos_ecef_m).all(axis=1)
    sd, var, sats, clk = ep.sd_m[ok], ep.var_m2[ok], ep.sat_pos_ecef_m[ok], ep.sat_clk_s[ok]
    systems = sorted(set(ep.system[ok].tolist()))
    n, k = sd.size, len(systems)
    if n - 3 - k < 1 or not np.isfinite(ep.x0_ecef_m).all():
        return EpochFit(False)
    sys_col = np.searchsorted(systems, ep.system[ok])

    def linearise(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (n,) and Jacobian (n, 3 + k) at state x (position, clocks)."""
        rng, los = geometric_range_m(sats, x[:3])
        H = np.zeros((n, 3 + k))
        H[:, :3] = -los
        H[np.arange(n), 3 + sys_col] = 1.0
        return sd - (rng - C_M_S * clk + x[3 + sys_col]), H

    x = np.concatenate([np.asarray(ep.x0_ecef_m, float), np.zeros(k)])
    wsqrt = 1.0 / np.sqrt(var)
    for _ in range(iterations):
        r, H = linearise(x)
        dx, *_ = np.linalg.lstsq(H * wsqrt[:, None], r * wsqrt, rcond=None)
        x += dx
        if np.linalg.norm(dx[:3]) < 1e-4:
            break
    r, H = linearise(x)
    N = H.T @ (H / var[:, None])
    sign, logdet_n = np.linalg.slogdet(N)
    if sign <= 0 or not np.isfinite(logdet_n):
        return EpochFit(False)
    # post-fit residual covariance R - H N^-1 H^T: its diagonal gives each residual's own sigma
    c_r = var - np.einsum("ij,ij->i", H, np.linalg.solve(N, H.T).T)
    w = r / np.sqrt(np.maximum(c_r, 1e-12 * var))
    t = float(np.sum(r**2 / var))
    return EpochFit(True, t, n - 3 - k, float(np.sum(np.log(var)) + logdet_n), x[:3].copy(), w,
                    ep.el_rad[ok], ep.cn0_dbhz[ok], 3 + k)


def reml_loglik(fit: EpochFit, scale2: float) -> float:
    """Restricted log-likelihood of one epoch's residual contrasts with R scaled by ``scale2``:
    -1/2 [dof log(2 pi) + log|s^2 R| + log|H^T (s^2 R)^-1 H| + T / s^2]."""
    # log|s^2 R| + log|H^T (s^2 R)^-1 H| = reml_base + (n - n_par) log s^2, and n - n_par = dof
    return -0.5 * (fit.dof * np.log(2 * np.pi) + fit.reml_base + fit.dof * np.log(scale2) + fit.t_stat / scale2)


@dataclass
class ConsistencySummary:
    """How a variance model fits (see the module docstring); ``n_*`` count epochs."""

    model: str
    n_calibration: int
    n_heldout: int
    scale: float  #: fitted sigma multiplier s (1: the stated variances were right on calibration)
    mean_t_dof: float
    median_t_dof: float
    exceed_95: float
    ks: float
    reml_per_dof: float
    w2_by_cn0: list[tuple[str, int, float]]
    w2_by_el: list[tuple[str, int, float]]
    bin_spread_cn0: float
    bin_spread_el: float


def _binned(values: np.ndarray, w2: np.ndarray, edges: tuple[float, ...], unit: str
            ) -> tuple[list[tuple[str, int, float]], float]:
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (values >= lo) & (values < hi)
        rows.append((f"{lo:g}-{hi:g} {unit}", int(m.sum()), float(np.mean(w2[m])) if m.any() else float("nan")))
    good = [v for _, c, v in rows if c >= MIN_BIN_COUNT]
    return rows, (max(good) / min(good)) if len(good) >= 2 else float("nan")


def summarise(model: str, fits: list[EpochFit], calibration: np.ndarray) -> ConsistencySummary:
    """Fit the scale on the epochs where ``calibration`` (bool, like ``fits``) is True and judge
    the model on the others.

    Raises ValueError when either part has no usable epoch.
    """
    cal = np.asarray(calibration, bool)
    if cal.size != len(fits):
        raise ValueError(f"calibration mask has {cal.size} entries for {len(fits)} epochs")
    ok = np.array([f.ok for f in fits])
    ci, hi = np.nonzero(ok & cal)[0], np.nonzero(ok & ~cal)[0]
    if ci.size == 0 or hi.size == 0:
        raise ValueError(f"need usable calibration and held-out epochs, got {ci.size} and {hi.size}")
    t = np.array([f.t_stat for f in fits])
    dof = np.array([f.dof for f in fits], float)
    s2 = float(t[ci].sum() / dof[ci].sum())
    th, dh = t[hi] / s2, dof[hi]
    p = chi2.cdf(th, dh)
    w2 = np.concatenate([fits[i].w ** 2 for i in hi]) / s2
    cn0 = np.concatenate([fits[i].cn0_dbhz for i in hi])
    el = np.rad2deg(np.concatenate([fits[i].el_rad for i in hi]))
    by_cn0, spread_cn0 = _binned(np.where(np.isfinite(cn0), cn0, -1.0), w2, CN0_BINS_DBHZ, "dB-Hz")
    by_el, spread_el = _binned(el, w2, EL_BINS_DEG, "deg")
    return ConsistencySummary(
        model=model, n_calibration=int(ci.size), n_heldout=int(hi.size), scale=float(np.sqrt(s2)),
        mean_t_dof=float(np.mean(th / dh)), median_t_dof=float(np.median(th / dh)),
        exceed_95=float(np.mean(th > chi2.ppf(0.95, dh))), ks=float(kstest(p, "uniform").statistic),
        reml_per_dof=float(sum(reml_loglik(fits[i], s2) for i in hi) / dh.sum()),
        w2_by_cn0=by_cn0, w2_by_el=by_el, bin_spread_cn0=spread_cn0, bin_spread_el=spread_el)
