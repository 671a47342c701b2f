"""The one trajectory type: what every estimator returns, every reader reads and every writer writes.

A :class:`Trajectory` is antenna positions over GPS time with per-epoch availability and status,
plus what an estimator knows beyond that where it knows it (attitude, velocity, body position,
covariance, latency, satellites used). Snapshot solvers, the graph (batch and fixed-lag), the
navigator, the UKF and the ground-truth readers all produce this type, so the evaluation, the
plots and the writers (solution CSV, TUM, RTKLIB ``.pos``) take any of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .frames import EnuFrame


@dataclass
class Trajectory:
    """Positions over time.

    Attributes
    ----------
    t_gps_s : (n,) continuous GPS seconds; for a static point, an empty array
    pos_ecef_m : (n, 3) antenna positions, NaN rows where no solution; (1, 3) for a static point
    available : (n,) bool
    static : True for a single fixed point valid at all times
    source : where it came from (a method name, a file)
    status : (n,) 'fix', 'dgnss', 'predicted' or 'unavailable' (None: 'fix' where available)
    quat_xyzw : (n, 4) R_enu_body as a quaternion, or None
    vel_enu_m_s : (n, 3) body velocity in ENU, or None
    body_enu_m : (n, 3) body-origin position in ``frame``'s ENU, or None
    cov_enu_m2 : (n, 3, 3) antenna position covariance in ENU, or None
    latency_s : (n,) processing time of each epoch (online estimators), or None
    n_sat : (n,) satellites used, or None;  hdop : (n,) horizontal DOP, or None
    clocks_s : constellation -> (n,) receiver clock (seconds)
    frame : the ENU frame of the ENU fields (None for plain position files)
    runtime_s : total processing time;  info : estimator details (iterations, counts, ...)
    extra : per-epoch columns a reader found beyond the positions
    """

    t_gps_s: np.ndarray
    pos_ecef_m: np.ndarray
    available: np.ndarray
    static: bool = False
    source: str = ""
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    status: np.ndarray | None = None
    quat_xyzw: np.ndarray | None = None
    vel_enu_m_s: np.ndarray | None = None
    body_enu_m: np.ndarray | None = None
    cov_enu_m2: np.ndarray | None = None
    latency_s: np.ndarray | None = None
    n_sat: np.ndarray | None = None
    hdop: np.ndarray | None = None
    clocks_s: dict[str, np.ndarray] = field(default_factory=dict)
    frame: EnuFrame | None = None
    runtime_s: float = float("nan")
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t_gps_s.size)

    @property
    def name(self) -> str:
        return self.source

    def status_words(self) -> np.ndarray:
        """(n,) status per epoch ('unavailable' wherever there is no position)."""
        n = len(self)
        st = np.asarray(self.status, dtype=object) if self.status is not None else np.full(n, "fix", dtype=object)
        return np.where(self.available, st, "unavailable")

    def enu_m(self, frame: EnuFrame | None = None) -> np.ndarray:
        """(n, 3) antenna positions in ENU of ``frame`` (default: the trajectory's own)."""
        f = frame or self.frame
        if f is None:
            raise ValueError(f"{self.source or 'trajectory'}: no ENU frame to express it in")
        return f.to_enu(self.pos_ecef_m)

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_poses(cls, t_s: np.ndarray, poses: list, vels: np.ndarray | None, clocks: dict[str, np.ndarray],
                   frame: EnuFrame, lever_arm_m: np.ndarray, cov: np.ndarray | None = None,
                   latency: np.ndarray | None = None, method: str = "") -> "Trajectory":
        """From body poses (``gtsam.Pose3`` T_enu_body, None where unknown) and the antenna
        lever arm (3,) in the body frame."""
        n = len(poses)
        pos = np.full((n, 3), np.nan)
        quat = np.full((n, 4), np.nan)
        ant = np.full((n, 3), np.nan)
        lever = np.asarray(lever_arm_m, float)
        for i, p in enumerate(poses):
            if p is None:
                continue
            pos[i] = p.translation()
            q = p.rotation().toQuaternion()
            quat[i] = [q.x(), q.y(), q.z(), q.w()]
            ant[i] = np.asarray(p.transformFrom(lever))
        ok = np.isfinite(ant).all(axis=1)
        ecef = np.full((n, 3), np.nan)
        if ok.any():
            ecef[ok] = frame.to_ecef(ant[ok])
        vel = np.full((n, 3), np.nan) if vels is None else np.asarray(vels, float)
        return cls(np.asarray(t_s, float), ecef, ok, source=method, quat_xyzw=quat, vel_enu_m_s=vel,
                   body_enu_m=pos, cov_enu_m2=cov, latency_s=latency, clocks_s=clocks, frame=frame)

    @classmethod
    def from_estimates(cls, estimates: list, frame: EnuFrame, name: str = "") -> "Trajectory":
        """From the navigator's per-epoch :class:`~pgnss_graph.navigation.navigator.NavEstimate`."""
        n = len(estimates)
        t = np.array([e.t_s for e in estimates], float)
        st = np.array([e.status for e in estimates], dtype=object)
        ecef = np.array([e.antenna_ecef_m for e in estimates], float).reshape(n, 3)
        ok = (st != "unavailable") & np.isfinite(ecef).all(axis=1)
        cov = None
        if any(e.cov_antenna_enu_m2 is not None for e in estimates):
            cov = np.array([e.cov_antenna_enu_m2 if e.cov_antenna_enu_m2 is not None else np.full((3, 3), np.nan)
                            for e in estimates])
        systems = sorted({s for e in estimates for s in e.clocks_s})
        clocks = {s: np.array([e.clocks_s.get(s, np.nan) for e in estimates]) for s in systems}
        lat = np.array([e.latency_s for e in estimates], float)
        return cls(t, ecef, ok, source=name, status=st,
                   quat_xyzw=np.array([e.quat_xyzw for e in estimates], float).reshape(n, 4),
                   vel_enu_m_s=np.array([e.vel_enu_m_s for e in estimates], float).reshape(n, 3),
                   body_enu_m=np.array([e.pos_enu_m for e in estimates], float).reshape(n, 3),
                   cov_enu_m2=cov, latency_s=lat, n_sat=np.array([e.n_sat for e in estimates], int),
                   clocks_s=clocks, frame=frame, runtime_s=float(np.nansum(lat)) if n else 0.0)

    # -- writers --------------------------------------------------------------------------------
    def to_csv(self, path: str | Path) -> Path:
        """The solution CSV (DESIGN section 12), one row per epoch."""
        from .gnss.time import split_gps_seconds
        from .io.solution_files import write_solution_csv

        week, tow = split_gps_seconds(self.t_gps_s)
        n = len(self)
        return write_solution_csv(path, week, tow, self.status_words(), self.pos_ecef_m,
                                  self.n_sat if self.n_sat is not None else np.zeros(n, int),
                                  self.hdop if self.hdop is not None else np.full(n, np.nan))

    def to_tum(self, path: str | Path, frame: EnuFrame | None = None) -> Path:
        """TUM (``t x y z qx qy qz qw``): antenna position in ENU, attitude R_enu_body (identity
        where unknown), available epochs only; ``evo`` reads it."""
        from .io.solution_files import atomic_write

        f = frame or self.frame
        enu = self.enu_m(f)
        n = len(self)
        q = self.quat_xyzw if self.quat_xyzw is not None else np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        with atomic_write(path) as fh:
            o = f.origin_ecef_m
            fh.write(f"# t_gps_s x y z qx qy qz qw: antenna position in ENU of ECEF origin "
                     f"{o[0]:.3f} {o[1]:.3f} {o[2]:.3f}\n")
            for i in np.nonzero(self.available)[0]:
                qq = q[i] if np.isfinite(q[i]).all() else (0.0, 0.0, 0.0, 1.0)
                fh.write(f"{self.t_gps_s[i]:.4f} {enu[i, 0]:.4f} {enu[i, 1]:.4f} {enu[i, 2]:.4f} "
                         f"{qq[0]:.8f} {qq[1]:.8f} {qq[2]:.8f} {qq[3]:.8f}\n")
        return Path(path)

    def to_pos(self, path: str | Path, inputs: list[str] | None = None, mode: str = "single") -> Path:
        """An RTKLIB-style ``.pos`` (ECEF, GPST) that RTKPLOT opens; available epochs only."""
        from .gnss.time import split_gps_seconds
        from .io.solution_files import write_pos

        week, tow = split_gps_seconds(self.t_gps_s)
        cov = None
        if self.cov_enu_m2 is not None and self.frame is not None:
            R = self.frame.R_enu_ecef
            cov = np.einsum("ji,njk,kl->nil", R, self.cov_enu_m2, R)
        n = len(self)
        return write_pos(path, week, tow, self.status_words(), self.pos_ecef_m,
                         self.n_sat if self.n_sat is not None else np.zeros(n, int), cov, inputs or [], mode)


__all__ = ["Trajectory"]
