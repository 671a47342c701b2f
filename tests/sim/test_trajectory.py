"""Ground-truth motion: closed loop, speed limits, and internal consistency (derivatives)."""

import numpy as np
import pytest

from pgnss_graph.sim.scenario import Vehicle
from pgnss_graph.sim.trajectory import Trajectory

CORNERS = np.array([[0.0, 0.0], [200.0, 0.0], [200.0, 120.0], [0.0, 120.0]])


@pytest.fixture(scope="module")
def traj():
    return Trajectory(CORNERS, Vehicle(laps=1, stop_probability=1.0), np.random.default_rng(1))


def test_loop_is_closed_and_starts_static(traj):
    m = traj.sample(np.array([0.0, traj.cfg.start_wait_s * 0.5, traj.duration_s]))
    assert np.allclose(m.pos_enu_m[0], m.pos_enu_m[-1], atol=1e-6)
    assert m.speed_m_s[1] == 0.0
    want = 2 * (200 + 120) - 4 * (2 - np.pi / 2) * traj.cfg.corner_radius_m
    assert traj.loop_length_m == pytest.approx(want, rel=1e-6)


def test_speed_and_acceleration_limits(traj):
    t = np.arange(0.0, traj.duration_s, 0.05)
    m = traj.sample(t)
    cfg = traj.cfg
    assert m.speed_m_s.max() <= cfg.max_speed_m_s + 1e-9
    a_long = np.diff(m.speed_m_s) / 0.05
    assert a_long.max() <= cfg.accel_m_s2 + 1e-6 and a_long.min() >= -cfg.decel_m_s2 - 1e-6
    turning = np.abs(m.yaw_rate_rad_s) > 1e-6
    assert np.all(m.speed_m_s[turning] <= cfg.turn_speed_m_s + 1e-9)
    # Stops before corners: the vehicle stands still somewhere after the start.
    assert np.any((m.speed_m_s[t > 20] == 0.0))


def test_velocity_acceleration_and_rates_are_derivatives(traj):
    t = np.arange(10.0, traj.duration_s - 10.0, 0.37)
    h = 1e-3
    m0, m, m1 = traj.sample(t - h), traj.sample(t), traj.sample(t + h)
    vel_fd = (m1.pos_enu_m - m0.pos_enu_m) / (2 * h)
    acc_fd = (m1.vel_enu_m_s - m0.vel_enu_m_s) / (2 * h)
    assert np.max(np.abs(vel_fd - m.vel_enu_m_s)) < 1e-3
    smooth = np.max(np.abs(acc_fd - m.acc_enu_m_s2), axis=1) < 1e-2
    assert smooth.mean() > 0.95  # acceleration is piecewise constant along the speed profile
    # Body angular rate from the rotation matrices: R^T dR/dt = [omega]x
    dr = (m1.R_enu_body() - m0.R_enu_body()) / (2 * h)
    w = np.einsum("nji,njk->nik", m.R_enu_body(), dr)
    omega_fd = np.column_stack([w[:, 2, 1], w[:, 0, 2], w[:, 1, 0]])
    assert np.max(np.abs(omega_fd - m.omega_body_rad_s)) < 2e-3


def test_body_pitches_and_rolls_realistically(traj):
    t = np.arange(0.0, traj.duration_s, 0.1)
    m = traj.sample(t)
    assert 0.05 < np.degrees(np.abs(m.pitch_rad)).max() < 3.0
    assert 0.05 < np.degrees(np.abs(m.roll_rad)).max() < 3.0
