"""LiDAR odometry: relative body poses against explicit SE(3) constructions, the covariance model,
unusable frames, and KISS-ICP on six real KITTI-format scans.

SE(3) here is written with matrices and scipy's expm/logm only (no GTSAM), so the checks are
independent of the code under test, which composes with gtsam.Pose3.
"""

import logging

import numpy as np
import pytest
from scipy.linalg import expm, logm
from scipy.spatial.transform import Rotation

from pgnss_graph.datasets.lidar_files import iter_kitti_bins
from pgnss_graph.datasets.ros_messages import gps_to_unix_ns
from pgnss_graph.datasets.rosbag_source import PointCloudFrame
from pgnss_graph.lidar.odometry import FramePoses, OdometrySettings, relative_poses, run_kiss_icp
from pgnss_graph.lidar.registration import PairRegistrationSettings, register_pair
from tests.conftest import data_path
from tests.lidar.scenes import cast, corner_scene

T0_GPS = 1_300_000_000.0


def hat(xi):
    """4 x 4 twist matrix of xi = [omega, v]."""
    w, v = xi[:3], xi[3:]
    return np.array([[0, -w[2], w[1], v[0]], [w[2], 0, -w[0], v[1]], [-w[1], w[0], 0, v[2]], [0, 0, 0, 0]])


def se3(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


# LiDAR mounted 1.2 m ahead of and 1.5 m above the body origin, yawed 90 deg and pitched 2 deg
R_BL = Rotation.from_euler("zy", [90.0, 2.0], degrees=True).as_matrix()
T_BL = np.array([1.2, -0.1, 1.5])
TBL = se3(R_BL, T_BL)


def expected_rel(Ti, Tj):
    return TBL @ np.linalg.inv(Ti) @ Tj @ np.linalg.inv(TBL)


def twist_trajectory(t, T0, xi):
    """T(t) = T0 expm(hat(xi) t): constant body twist."""
    return np.array([T0 @ expm(hat(xi) * tt) for tt in t])


def test_relative_poses_at_frame_times_match_the_explicit_composition():
    rng = np.random.default_rng(0)
    n = 12
    t = T0_GPS + 0.1 * np.arange(n)
    # arbitrary (not constant-twist) LiDAR poses
    T = np.array([se3(Rotation.from_rotvec(rng.normal(0, 0.3, 3)).as_matrix(), rng.normal(0, 5, 3))
                  for _ in range(n)])
    fp = FramePoses(t, T)
    ep = t[[1, 3, 4, 8, 11]]
    rel = relative_poses(fp, ep, R_BL, T_BL, OdometrySettings(max_gap_s=1.0))
    assert [(r.k_prev, r.k) for r in rel] == [(0, 1), (1, 2), (2, 3), (3, 4)]
    for r in rel:
        want = expected_rel(T[[1, 3, 4, 8, 11][r.k_prev]], T[[1, 3, 4, 8, 11][r.k]])
        assert np.allclose(r.T_prev_curr.matrix(), want, atol=1e-9)


def test_relative_poses_between_frames_follow_the_constant_twist():
    T0 = se3(Rotation.from_euler("xyz", [3, -2, 40], degrees=True).as_matrix(), [10.0, -4.0, 0.3])
    xi = np.array([0.01, -0.02, 0.25, 8.0, 0.3, 0.05])  # turning at 14 deg/s, 8 m/s forward
    t = T0_GPS + 0.1 * np.arange(31)
    fp = FramePoses(t, twist_trajectory(t - t[0], T0, xi))
    ep = T0_GPS + np.array([0.03, 0.57, 1.21, 1.99, 2.64])  # epochs between frames
    rel = relative_poses(fp, ep, R_BL, T_BL, OdometrySettings(max_gap_s=0.2))
    assert len(rel) == 4
    truth = twist_trajectory(ep - t[0], T0, xi)
    for r in rel:
        assert np.allclose(r.T_prev_curr.matrix(), expected_rel(truth[r.k_prev], truth[r.k]), atol=1e-9)


def test_interpolation_is_the_geodesic_between_frames():
    rng = np.random.default_rng(1)
    A = se3(Rotation.from_rotvec(rng.normal(0, 0.5, 3)).as_matrix(), rng.normal(0, 3, 3))
    B = A @ se3(Rotation.from_rotvec([0.2, -0.1, 0.6]).as_matrix(), [1.5, 0.2, -0.1])
    fp = FramePoses(np.array([0.0, 0.1]), np.array([A, B]))
    L = np.real(logm(np.linalg.inv(A) @ B))
    for tau in (0.0, 0.25, 0.5, 0.9, 1.0):
        assert np.allclose(fp.pose_at(0.1 * tau), A @ expm(tau * L), atol=1e-9)
    assert fp.pose_at(-0.01) is None and fp.pose_at(0.11) is None


def test_gaps_and_uncovered_epochs_give_no_relative_pose():
    T0 = np.eye(4)
    xi = np.array([0, 0, 0.1, 5.0, 0, 0])
    t = T0_GPS + 0.1 * np.arange(41)
    keep = ~((t > T0_GPS + 1.15) & (t < T0_GPS + 2.05))  # frames 1.1 and 2.1 s: a 1.0 s gap
    fp = FramePoses(t[keep], twist_trajectory(t[keep] - t[0], T0, xi))
    s = OdometrySettings(max_gap_s=0.5)
    ep = T0_GPS + np.array([0.05, 1.05, 2.15, 3.05, 3.95, 4.5])  # the last is after the last frame
    rel = relative_poses(fp, ep, R_BL, T_BL, s)
    assert [(r.k_prev, r.k) for r in rel] == [(0, 1), (2, 3), (3, 4)]
    assert fp.max_gap_between(ep[1], ep[2]) == pytest.approx(1.0, abs=1e-6)
    # a gap just within the limit is bridged
    rel = relative_poses(fp, ep, R_BL, T_BL, OdometrySettings(max_gap_s=1.05))
    assert [(r.k_prev, r.k) for r in rel] == [(0, 1), (1, 2), (2, 3), (3, 4)]
    # an epoch outside the registered span breaks the chain: 4 -> 5 is not bridged either
    assert relative_poses(FramePoses(np.zeros(0), np.zeros((0, 4, 4))), ep, R_BL, T_BL, s) == []


def test_covariance_grows_with_the_distance_travelled():
    s = OdometrySettings(trans_floor_m=0.02, trans_per_m=0.01, rot_floor_rad=5e-3, rot_per_m=1e-3,
                         max_gap_s=1.0)
    T0 = np.eye(4)
    t = T0_GPS + 0.1 * np.arange(11)
    sig_t = []
    for speed in (0.0, 2.0, 10.0, 25.0):
        xi = np.array([0, 0, 0.05, speed, 0.0, 0.0])
        fp = FramePoses(t, twist_trajectory(t - t[0], T0, xi))
        (r,) = relative_poses(fp, t[[0, 10]], np.eye(3), np.zeros(3), s)
        d = np.linalg.norm(r.T_prev_curr.translation())
        want = np.linalg.inv(fp.T_odom_lidar[0]) @ fp.T_odom_lidar[-1]  # identity extrinsics
        assert d == pytest.approx(np.linalg.norm(want[:3, 3]), rel=1e-9)
        sr, st = s.rot_floor_rad + s.rot_per_m * d, s.trans_floor_m + s.trans_per_m * d
        assert np.allclose(r.covariance_6x6, np.diag([sr] * 3 + [st] * 3) ** 2, rtol=1e-12)
        sig_t.append(np.sqrt(r.covariance_6x6[3, 3]))
    assert sig_t[0] == pytest.approx(s.trans_floor_m)
    assert np.all(np.diff(sig_t) > 0)


def _frame(k, points, rate_hz=10.0):
    fields = np.zeros(len(points), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    return PointCloudFrame(gps_to_unix_ns(T0_GPS + k / rate_hz), np.asarray(points, float), None, fields)


def test_unusable_frames_are_skipped_with_a_logged_reason(caplog):
    scan = cast(corner_scene(), n_rings=16, n_cols=720).points  # a static sensor in a corner
    frames = [_frame(0, scan), _frame(1, np.zeros((0, 3))), _frame(2, scan),
              _frame(3, np.full((20000, 3), np.nan)), _frame(4, scan), _frame(5, scan[:100]),
              _frame(6, scan), _frame(6, scan)]  # the last repeats a time stamp
    with caplog.at_level(logging.WARNING, logger="pgnss_graph.lidar"):
        fp = run_kiss_icp(frames, OdometrySettings(deskew=False))
    assert len(fp) == 4 and len(fp.skipped) == 4
    assert np.allclose(fp.t_s, T0_GPS + np.array([0.0, 0.2, 0.4, 0.6]), atol=1e-6)
    assert "frame 1" in fp.skipped[0] and "0 usable points" in fp.skipped[0]
    assert "frame 3" in fp.skipped[1] and "0 usable points" in fp.skipped[1]
    assert "frame 5" in fp.skipped[2] and "100 usable points" in fp.skipped[2]
    assert "frame 7" in fp.skipped[3] and "not after the previous frame" in fp.skipped[3]
    logged = [r.getMessage() for r in caplog.records if r.name == "pgnss_graph.lidar"]
    assert sum("usable points" in m for m in logged) == 3 and any("time stamp" in m for m in logged)
    # the sensor did not move: every pose stays at the first
    for T in fp.T_odom_lidar:
        assert np.linalg.norm(T[:3, 3]) < 0.01 and np.allclose(T[:3, :3], np.eye(3), atol=1e-3)


@pytest.fixture(scope="module")
def kitti6():
    folder = data_path("kitti-6-frames")
    frames = list(iter_kitti_bins(folder))
    # KISS-ICP itself on the full 64-beam frames (the per-frame budget is measured against the
    # truth in tests/lidar/test_scan_pairs.py)
    fp = run_kiss_icp(frames, OdometrySettings(deskew=False, max_points_per_frame=None))
    steps = [np.linalg.inv(fp.T_odom_lidar[i - 1]) @ fp.T_odom_lidar[i] for i in range(1, len(fp))]
    return frames, fp, steps


@pytest.mark.realdata
def test_kiss_icp_on_real_kitti_frames_gives_a_consistent_motion(kitti6):
    frames, fp, steps = kitti6
    assert len(frames) == 6 and len(fp) == 6 and fp.skipped == []
    trans = np.array([T[:3, 3] for T in steps])
    norms = np.linalg.norm(trans, axis=1)
    rot = np.array([Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True) for T in steps])
    print("KISS-ICP per-frame translation (m):", np.round(norms, 4), "yaw (deg):", np.round(rot[:, 2], 3))
    assert np.all((norms > 0.5) & (norms < 1.0))  # a car at 5-10 m/s, 10 Hz
    assert np.all(np.abs(norms / np.median(norms) - 1) < 0.10)  # the frames agree with each other
    assert np.all(trans[:, 0] / norms > 0.99)  # forward, along the LiDAR's x axis
    assert np.all(np.abs(rot[:, 2]) < 1.0) and np.all(np.abs(rot[:, :2]) < 0.5)


@pytest.mark.realdata
def test_kiss_icp_agrees_with_point_to_plane_icp_frame_by_frame(kitti6):
    """An independent registration of each consecutive pair (Open3D point-to-plane ICP; 0.5 m
    voxels to keep the test short)."""
    frames, _, steps = kitti6
    s = PairRegistrationSettings(voxel_size_m=0.5)
    for i, T in enumerate(steps, start=1):
        P = register_pair(frames[i].points, frames[i - 1].points, settings=s).T_target_source
        E = np.linalg.inv(P) @ T
        assert np.linalg.norm(E[:3, 3]) < 0.05
        assert np.degrees(np.linalg.norm(Rotation.from_matrix(E[:3, :3]).as_rotvec())) < 0.1


_POSES_SCRIPT = """
import sys, numpy as np
from pgnss_graph.datasets.lidar_files import iter_kitti_bins
from pgnss_graph.lidar.odometry import OdometrySettings, run_kiss_icp
fp = run_kiss_icp(list(iter_kitti_bins(sys.argv[1])), OdometrySettings(deskew=False, max_points_per_frame=None))
np.save(sys.argv[2], np.asarray(fp.T_odom_lidar))
"""


@pytest.mark.realdata
def test_kiss_icp_repeats_bit_for_bit_in_two_processes(tmp_path):
    """KISS-ICP's TBB reductions sum in the threads' order; with several threads two processes
    running at once gave poses 1e-13 apart. OdometrySettings.max_threads (1) makes them equal."""
    import subprocess
    import sys

    folder = data_path("kitti-6-frames")
    outs = [tmp_path / f"poses{i}.npy" for i in range(2)]
    procs = [subprocess.Popen([sys.executable, "-c", _POSES_SCRIPT, str(folder), str(o)]) for o in outs]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    a, b = (np.load(o) for o in outs)
    assert a.shape == (6, 4, 4) and np.array_equal(a, b)
