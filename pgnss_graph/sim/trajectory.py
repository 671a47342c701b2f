"""The rover's ground-truth motion: a closed loop with rounded corners and an urban speed profile.

The path is a sequence of straight lines and circular arcs (arc length ``s``). The speed profile
respects a top speed, a corner speed, acceleration and deceleration limits, a static start and
optional stops before corners. Within each 0.1 m step the acceleration is constant, so position,
velocity and acceleration evaluated at any time are mutually consistent (the IMU integrates back
to the trajectory). The body origin follows the terrain (``terrain.Terrain``: its height,
gradient and Hessian give the vertical velocity and acceleration analytically; ``s`` is the
horizontal arc length), pitched and rolled by the grade under it, and the body pitches and rolls
on its suspension on top (``_build_body_motion``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import Vehicle
from .terrain import Terrain, flat_terrain

_DS_M = 0.1


@dataclass
class _Segment:
    kind: str  # 'line' or 'arc'
    s0: float
    length: float
    p0: np.ndarray  # line start, or arc centre
    heading0: float  # line heading, or arc start heading
    radius: float = 0.0
    turn: float = 0.0  # +1 left (counter-clockwise), -1 right


@dataclass
class MotionSample:
    """Ground truth at times t (n,).

    Attributes
    ----------
    t_s : (n,) seconds since the scenario start
    pos_enu_m : (n, 3) body origin in ENU
    yaw_rad : (n,) heading of the body x axis from east, counter-clockwise
    vel_enu_m_s, acc_enu_m_s2 : (n, 3)
    yaw_rate_rad_s : (n,)
    speed_m_s : (n,)
    """

    t_s: np.ndarray
    pos_enu_m: np.ndarray
    yaw_rad: np.ndarray
    vel_enu_m_s: np.ndarray
    acc_enu_m_s2: np.ndarray
    yaw_rate_rad_s: np.ndarray
    speed_m_s: np.ndarray
    roll_rad: np.ndarray
    pitch_rad: np.ndarray
    omega_body_rad_s: np.ndarray

    def R_enu_body(self) -> np.ndarray:
        """(n, 3, 3) body-to-ENU rotations R = Rz(yaw) Ry(pitch) Rx(roll)."""
        return euler_zyx_to_R(self.roll_rad, self.pitch_rad, self.yaw_rad)


def euler_zyx_to_R(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    r = np.empty((np.size(yaw), 3, 3))
    r[:, 0, 0] = cy * cp
    r[:, 0, 1] = cy * sp * sr - sy * cr
    r[:, 0, 2] = cy * sp * cr + sy * sr
    r[:, 1, 0] = sy * cp
    r[:, 1, 1] = sy * sp * sr + cy * cr
    r[:, 1, 2] = sy * sp * cr - cy * sr
    r[:, 2, 0] = -sp
    r[:, 2, 1] = cp * sr
    r[:, 2, 2] = cp * cr
    return r


class Trajectory:
    """Closed-loop ground truth: ``sample(t)`` evaluates the motion at any times."""

    def __init__(self, corners_enu_m: np.ndarray, cfg: Vehicle, rng: np.random.Generator,
                 terrain: Terrain | None = None) -> None:
        self.cfg = cfg
        self.terrain = terrain if terrain is not None else flat_terrain()
        self.segments = _rounded_loop(np.asarray(corners_enu_m, float), cfg.corner_radius_m)
        self.loop_length_m = self.segments[-1].s0 + self.segments[-1].length
        self._build_profile(rng)

    # -- path geometry -------------------------------------------------------------------
    def _geometry(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (n, 2), heading (n,), curvature (n,) at arc lengths s (wrapped per lap)."""
        s = np.mod(s, self.loop_length_m)
        starts = np.array([g.s0 for g in self.segments])
        idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(self.segments) - 1)
        pos = np.zeros((s.size, 2))
        head = np.zeros(s.size)
        curv = np.zeros(s.size)
        for k, g in enumerate(self.segments):
            m = idx == k
            if not np.any(m):
                continue
            u = s[m] - g.s0
            if g.kind == "line":
                d = np.array([np.cos(g.heading0), np.sin(g.heading0)])
                pos[m] = g.p0 + u[:, None] * d
                head[m] = g.heading0
            else:
                h = g.heading0 + g.turn * u / g.radius
                # Centre -> point direction is the heading rotated by -90 deg (left turn).
                ang = h - g.turn * np.pi / 2
                pos[m] = g.p0 + g.radius * np.column_stack([np.cos(ang), np.sin(ang)])
                head[m] = h
                curv[m] = g.turn / g.radius
        return pos, head, curv

    # -- speed profile -------------------------------------------------------------------
    def _build_profile(self, rng: np.random.Generator) -> None:
        cfg = self.cfg
        total = self.loop_length_m * cfg.laps
        n = int(np.ceil(total / _DS_M)) + 1
        s = np.linspace(0.0, total, n)
        _, _, curv = self._geometry(s)
        vmax = np.where(curv != 0.0, cfg.turn_speed_m_s, cfg.max_speed_m_s)
        vmax[0] = vmax[-1] = 0.0
        dwell = np.zeros(n)
        dwell[0] = cfg.start_wait_s
        # Stops before some corners (traffic lights), anywhere in the loop.
        arc_starts = [g.s0 + lap * self.loop_length_m for lap in range(cfg.laps)
                      for g in self.segments if g.kind == "arc"]
        for a in arc_starts:
            if rng.random() < cfg.stop_probability:
                i = int(np.clip(round((a - 2.0) / _DS_M), 1, n - 2))
                vmax[i] = 0.0
                dwell[i] = rng.uniform(*cfg.stop_duration_s)
        v = vmax.copy()
        ds = np.diff(s)
        for i in range(n - 1):
            v[i + 1] = min(v[i + 1], np.sqrt(v[i] ** 2 + 2 * cfg.accel_m_s2 * ds[i]))
        for i in range(n - 2, -1, -1):
            v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * cfg.decel_m_s2 * ds[i]))
        dt = 2 * ds / np.maximum(v[:-1] + v[1:], 1e-9)
        # Node times including dwell: node i is reached at t_arr[i] and left at t_dep[i].
        t_dep = np.zeros(n)
        t_arr = np.zeros(n)
        t = 0.0
        for i in range(n):
            t_arr[i] = t
            t += dwell[i]
            t_dep[i] = t
            if i < n - 1:
                t += dt[i]
        self._s, self._v, self._t_arr, self._t_dep = s, v, t_arr, t_dep
        self._acc = np.diff(v) / np.maximum(dt, 1e-12)
        self.duration_s = float(t_arr[-1])
        if cfg.duration_s is not None:
            self.duration_s = min(self.duration_s, cfg.duration_s)
        self.distance_m = float(self._s_v_a(np.array([self.duration_s]))[0][0])
        self._build_body_motion(rng)

    def _build_body_motion(self, rng: np.random.Generator) -> None:
        """Suspension pitch and roll: squat/dive with longitudinal acceleration, lean with lateral
        acceleration (first-order lag), and road-excited oscillations that grow with speed. A real
        body never rides perfectly level; a LiDAR that did would see the road and parallel walls
        identically in every frame."""
        cfg = self.cfg
        dt = 0.01
        t = np.arange(0.0, self._t_arr[-1] + 2 * dt, dt)
        s, v, a = self._s_v_a(t)
        _, _, curv = self._geometry(s)
        a_lat = v**2 * curv
        lag = np.exp(-dt / 0.3)
        pa = np.zeros(t.size)
        la = np.zeros(t.size)
        for i in range(1, t.size):
            pa[i] = lag * pa[i - 1] + (1 - lag) * a[i]
            la[i] = lag * la[i - 1] + (1 - lag) * a_lat[i]
        amp = np.deg2rad(cfg.body_oscillation_deg) * (0.15 + 0.85 * np.minimum(v / 8.0, 1.0))
        f = cfg.body_oscillation_hz
        ph = rng.uniform(0, 2 * np.pi, 4)
        osc_p = amp * (0.7 * np.sin(2 * np.pi * f * t + ph[0]) + 0.3 * np.sin(2 * np.pi * 1.73 * f * t + ph[1]))
        osc_r = amp * (0.6 * np.sin(2 * np.pi * 0.83 * f * t + ph[2]) + 0.4 * np.sin(2 * np.pi * 2.1 * f * t + ph[3]))
        self._bt = t
        self._pitch = -np.deg2rad(cfg.pitch_per_accel_deg_per_m_s2) * pa + osc_p
        self._roll = np.deg2rad(cfg.roll_per_lat_accel_deg_per_m_s2) * la + osc_r
        if not self.terrain.flat:
            # The grade under the body: nose up climbing (R = Rz Ry Rx: a positive pitch puts the
            # nose down), the left side up where the ground rises to the left.
            p2, head, _ = self._geometry(s)
            g = self.terrain.gradient(p2)
            along = g[:, 0] * np.cos(head) + g[:, 1] * np.sin(head)
            across = -g[:, 0] * np.sin(head) + g[:, 1] * np.cos(head)
            self._pitch = self._pitch - np.arctan(along)
            self._roll = self._roll + np.arctan(across)
        self._pitch_rate = np.gradient(self._pitch, dt)
        self._roll_rate = np.gradient(self._roll, dt)

    def _s_v_a(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.asarray(t, float), 0.0, self._t_arr[-1])
        # Interval i: from departure at node i to arrival at node i+1.
        i = np.clip(np.searchsorted(self._t_dep, t, side="right") - 1, 0, self._s.size - 2)
        tau = np.maximum(t - self._t_dep[i], 0.0)
        a = self._acc[i]
        v0 = self._v[i]
        sv = self._s[i] + v0 * tau + 0.5 * a * tau**2
        vv = v0 + a * tau
        # Past the arrival at node i+1: dwelling there (a stop), not moving.
        dwell_at_next = t >= self._t_arr[i + 1]
        sv = np.where(dwell_at_next, self._s[i + 1], sv)
        vv = np.where(dwell_at_next, self._v[i + 1], vv)
        aa = np.where(dwell_at_next | (vv <= 0.0), 0.0, a)
        return sv, np.maximum(vv, 0.0), aa

    def sample(self, t_s: np.ndarray, body_height_m: float | None = None) -> MotionSample:
        """Ground truth at times ``t_s`` (seconds since the start)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        s, v, a = self._s_v_a(t)
        p2, head, curv = self._geometry(s)
        z = self.cfg.body_height_m if body_height_m is None else body_height_m
        pos = np.column_stack([p2, np.full(t.size, z)])
        tang = np.column_stack([np.cos(head), np.sin(head), np.zeros(t.size)])
        left = np.column_stack([-np.sin(head), np.cos(head), np.zeros(t.size)])
        vel = v[:, None] * tang
        acc = a[:, None] * tang + (v**2 * curv)[:, None] * left
        if not self.terrain.flat:
            # z = h(x, y): dz/dt = grad h . v_xy, d2z/dt2 = v_xy' H v_xy + grad h . a_xy.
            g = self.terrain.gradient(p2)
            hess = self.terrain.hessian(p2)
            pos[:, 2] += self.terrain.height_m(p2)
            vel[:, 2] = np.einsum("ni,ni->n", g, vel[:, :2])
            acc[:, 2] = np.einsum("ni,nij,nj->n", vel[:, :2], hess, vel[:, :2]) + np.einsum("ni,ni->n", g, acc[:, :2])
        roll = np.interp(t, self._bt, self._roll)
        pitch = np.interp(t, self._bt, self._pitch)
        rd = np.interp(t, self._bt, self._roll_rate)
        pd = np.interp(t, self._bt, self._pitch_rate)
        yd = v * curv
        # ZYX Euler kinematics: body angular rate from Euler-angle rates.
        omega = np.column_stack([rd - yd * np.sin(pitch),
                                 pd * np.cos(roll) + yd * np.sin(roll) * np.cos(pitch),
                                 -pd * np.sin(roll) + yd * np.cos(roll) * np.cos(pitch)])
        return MotionSample(t, pos, head, vel, acc, yd, v, roll, pitch, omega)


def _rounded_loop(corners: np.ndarray, radius: float) -> list[_Segment]:
    """Lines and arcs of a closed polygon with corners rounded to ``radius``; starts mid-edge."""
    n = len(corners)
    segs: list[_Segment] = []
    # Tangent points: for each corner, where the arc starts and ends.
    entries, exits, arcs = [], [], []
    for i in range(n):
        prev, cur, nxt = corners[i - 1], corners[i], corners[(i + 1) % n]
        d_in = (cur - prev) / np.linalg.norm(cur - prev)
        d_out = (nxt - cur) / np.linalg.norm(nxt - cur)
        cross = d_in[0] * d_out[1] - d_in[1] * d_out[0]
        turn_angle = np.arctan2(cross, float(np.dot(d_in, d_out)))
        half = abs(turn_angle) / 2
        r = min(radius, 0.45 * min(np.linalg.norm(cur - prev), np.linalg.norm(nxt - cur))
                / max(np.tan(half), 1e-9))
        tan_len = r * np.tan(half)
        entries.append(cur - d_in * tan_len)
        exits.append(cur + d_out * tan_len)
        turn = 1.0 if cross > 0 else -1.0
        left_in = np.array([-d_in[1], d_in[0]])
        arcs.append((entries[-1] + turn * r * left_in, r, np.arctan2(d_in[1], d_in[0]), turn,
                     abs(turn_angle) * r))
    # Start in the middle of edge 0 -> 1.
    s = 0.0
    mid = 0.5 * (exits[0] + entries[1])
    order = list(range(1, n)) + [0]
    start = mid
    for i in order:
        end = entries[i]
        seg_len = float(np.linalg.norm(end - start))
        head = float(np.arctan2(*(end - start)[::-1]))
        segs.append(_Segment("line", s, seg_len, start.copy(), head))
        s += seg_len
        centre, r, h0, turn, arc_len = arcs[i]
        segs.append(_Segment("arc", s, float(arc_len), centre, h0, float(r), turn))
        s += arc_len
        start = exits[i]
    end = mid
    seg_len = float(np.linalg.norm(end - start))
    segs.append(_Segment("line", s, seg_len, start.copy(), float(np.arctan2(*(end - start)[::-1]))))
    return segs
