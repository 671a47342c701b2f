"""The per-frame point budget against explicit range images."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.datasets.rosbag_source import PointCloudFrame
from pgnss_graph.lidar.budget import (DEFAULT_MAX_POINTS, column_stride, every_kth_line, kept_column_gap_rad,
                                      line_stride, thin_frame, thin_indices)


def _frame(n_beams: int, n_cols: int, ring_field: bool = True, drop_share: float = 0.0,
           far_above_m: float | None = None) -> PointCloudFrame:
    """A spinning sensor's frame: a cylinder wall 20 m away, column-major as drivers write it
    (``far_above_m``: the beams above the horizon see a wall that far instead)."""
    rng = np.random.default_rng(0)
    az = -np.pi + (np.arange(n_cols) + 0.5) * 2 * np.pi / n_cols
    el = np.deg2rad(np.linspace(-22.5, 22.5, n_beams))
    A, E = np.meshgrid(az, el, indexing="ij")  # (cols, beams)
    R = np.where(E > 0, far_above_m, 20.0) if far_above_m is not None else np.full(A.shape, 20.0)
    pts = np.stack([R * np.cos(A), R * np.sin(A), R * np.tan(E)], -1).reshape(-1, 3)
    ring = np.broadcast_to(np.arange(n_beams), A.shape).reshape(-1)
    t = np.broadcast_to(np.arange(n_cols)[:, None] * 0.1 / n_cols, A.shape).reshape(-1)
    keep = rng.uniform(size=len(pts)) >= drop_share  # returns lost to the sky
    dt = [("x", "f4"), ("y", "f4"), ("z", "f4")] + ([("ring", "u2")] if ring_field else [])
    f = np.zeros(int(keep.sum()), dt)
    f["x"], f["y"], f["z"] = pts[keep].T
    if ring_field:
        f["ring"] = ring[keep]
    return PointCloudFrame(0, pts[keep], t[keep], f)


def test_frames_within_the_budget_are_kept_whole():
    fr = _frame(32, 1024)
    assert len(fr.points) == DEFAULT_MAX_POINTS and thin_frame(fr, DEFAULT_MAX_POINTS) is fr
    assert thin_frame(_frame(64, 1024), None).points.shape == (65536, 3)


@pytest.mark.parametrize("beams, cols, k", [(64, 1024, 2), (128, 1024, 4), (64, 2048, 4), (128, 2048, 8)])
def test_dense_frames_keep_every_beam_and_every_kth_column(beams, cols, k):
    fr = _frame(beams, cols)
    assert column_stride(len(fr.points), DEFAULT_MAX_POINTS) == k
    out = thin_frame(fr, DEFAULT_MAX_POINTS)
    assert len(out.points) == beams * cols // k <= DEFAULT_MAX_POINTS
    assert set(out.fields["ring"].tolist()) == set(range(beams))  # the vertical resolution is the sensor's
    az = np.unique(np.round(np.arctan2(out.points[:, 1], out.points[:, 0]), 9))
    step = np.diff(az)
    assert step == pytest.approx(np.full(step.size, 2 * np.pi * k / cols), rel=1e-6)  # uniform in azimuth
    # per-point times and fields follow their points
    i = thin_indices(fr.points, np.asarray(fr.fields["ring"]), DEFAULT_MAX_POINTS)
    assert np.array_equal(out.time_s, fr.time_s[i]) and np.array_equal(out.fields, fr.fields[i])


def test_lost_returns_do_not_shift_the_columns():
    """A quarter of the returns missing (sky): the column width is estimated from the returns
    (2 pi beams / returns), so the bins are wider than the sensor's, but 1/k of the returns and
    every beam are still kept."""
    fr = _frame(128, 1024, drop_share=0.25)
    out = thin_frame(fr, DEFAULT_MAX_POINTS)
    assert len(out.points) <= DEFAULT_MAX_POINTS * 1.05
    assert len(out.points) == pytest.approx(len(fr.points) / column_stride(len(fr.points), DEFAULT_MAX_POINTS),
                                            rel=0.05)
    assert set(out.fields["ring"].tolist()) == set(range(128))


def test_without_a_ring_field_every_kth_return():
    fr = _frame(64, 1024, ring_field=False)
    out = thin_frame(fr, DEFAULT_MAX_POINTS)
    assert np.array_equal(out.points, fr.points[::2])


def test_the_odometry_sees_the_frame_the_walls_see():
    """96 beams x 1024 columns: every 3rd column of 1024 keeps 342 of them, 32,832 returns, a
    little over the budget; the live LiDAR thins once, so KISS-ICP registers all of those and not
    a second thinning of them."""
    from pgnss_graph.navigation.events import LidarEvent
    from pgnss_graph.navigation.lidar import LiveLidar

    fr = _frame(96, 1024)
    once = thin_frame(fr, DEFAULT_MAX_POINTS)
    assert len(once.points) == 342 * 96 > DEFAULT_MAX_POINTS
    live = LiveLidar(np.eye(4))
    live.on_frame(LidarEvent(0.0, fr, 0))
    _, _, _, raw, deskewed, ring, raw_ring = live._latest
    assert len(raw) == len(deskewed) == len(ring) == len(raw_ring) == len(once.points)


@pytest.mark.parametrize("beams, cols, drop, k", [(128, 1024, 0.0, 4), (64, 1024, 0.0, 2), (128, 1024, 0.3, 3),
                                                  (32, 1024, 0.0, 1)])
def test_kept_column_gap_is_k_bins_of_the_estimated_columns(beams, cols, drop, k):
    fr = _frame(beams, cols, drop_share=drop)
    gap = kept_column_gap_rad(fr.points, np.asarray(fr.fields["ring"]), DEFAULT_MAX_POINTS)
    if k == 1:
        assert gap is None
        return
    n_bins = len(fr.points) // beams  # 2 pi beams / returns per bin
    assert column_stride(len(fr.points), DEFAULT_MAX_POINTS) == k
    assert gap == pytest.approx(k * 2 * np.pi / n_bins, rel=1e-12)
    if drop == 0.0:  # every return there: the bins are the sensor's columns, and the kept ones that far apart
        out = thin_frame(fr, DEFAULT_MAX_POINTS)
        az = np.unique(np.round(np.arctan2(out.points[:, 1], out.points[:, 0]), 9))
        assert np.median(np.diff(az)) == pytest.approx(gap, rel=1e-6)
    assert kept_column_gap_rad(fr.points, None, DEFAULT_MAX_POINTS) is None


def test_the_odometry_of_a_thinned_frame_registers_out_to_one_voxel_of_column_gap():
    """A 128-beam frame keeps every 4th column, 1.4 deg apart: 1.5 m voxels at 61 m, so the wall
    its beams above the horizon see 80 m away stays out of KISS-ICP's map, while the deskewed
    frame it returns for the walls, the features and the match keeps it. A 64-beam frame's kept
    columns are one voxel apart at 122 m, beyond the odometry's 100 m: registered on its whole
    range. Both ways in: the odometry thinning itself, and the live LiDAR thinning before it."""
    from pgnss_graph.lidar.odometry import KissIcpOdometry, OdometrySettings
    from pgnss_graph.navigation.events import LidarEvent
    from pgnss_graph.navigation.lidar import LiveLidar

    s = OdometrySettings()
    assert s.thinned_gap_voxels == 1.0 and s.voxel_size_m == 1.5 and s.max_range_m == 100.0
    for beams, limit_m in ((128, 1.5 / (4 * 2 * np.pi / 1024)), (64, None)):
        fr = _frame(beams, 1024, far_above_m=80.0)
        once = thin_frame(fr, DEFAULT_MAX_POINTS)
        assert 0 < np.count_nonzero(np.linalg.norm(once.points, axis=1) < 60.0) < len(once.points)
        odo = KissIcpOdometry(s)
        desk, _ = odo.register(fr, 0)
        live = LiveLidar(np.eye(4), s)
        live.on_frame(LidarEvent(0.0, fr, 0))
        for got, icp in ((desk, odo._icp), (live._latest[4], live._odo._icp)):
            assert len(got) == len(once.points)  # every return in range, deskewed
            mapped = np.linalg.norm(np.asarray(icp.local_map.point_cloud()), axis=1)
            assert mapped.min() < 25.0
            if limit_m is None:
                assert mapped.max() > 75.0
            else:
                assert 60.0 < limit_m < 62.0 and mapped.max() < limit_m
    # None: the whole range
    odo = KissIcpOdometry(OdometrySettings(thinned_gap_voxels=None))
    odo.register(_frame(128, 1024, far_above_m=80.0), 0)
    assert np.linalg.norm(np.asarray(odo._icp.local_map.point_cloud()), axis=1).max() > 75.0


def test_registering_within_no_range_is_kiss_icps_own_registration():
    """``register_within`` is KISS-ICP's ``register_frame`` step for step: with no range limit
    the two give the same poses and points, bit for bit, over a moving sequence (a KISS-ICP
    release that changes its steps fails here)."""
    from kiss_icp.kiss_icp import KissICP

    from pgnss_graph.lidar.odometry import KissIcpOdometry, register_within

    a, b = KissIcpOdometry()._icp, KissIcpOdometry()._icp
    assert isinstance(a, KissICP)
    base = _frame(32, 1024, far_above_m=45.0)
    for k in range(4):
        pts = np.asarray(base.points, float) - [0.4 * k, 0.1 * k, 0.0]
        t = np.asarray(base.time_s, float)
        fa, sa = a.register_frame(pts, t)
        fb, sb, _ = register_within(b, pts, t, None)
        assert np.array_equal(fa, fb) and np.array_equal(sa, sb) and np.array_equal(a.last_pose, b.last_pose)
    assert np.linalg.norm(a.last_pose[:3, 3]) > 0.5  # it moved


@pytest.mark.parametrize("lines, cap, k", [(16, 32, 1), (32, 32, 1), (48, 32, 1), (64, 32, 2), (65, 32, 2),
                                           (100, 32, 3), (128, 32, 4), (128, None, 1), (128, 0, 1)])
def test_line_stride(lines, cap, k):
    assert line_stride(lines, cap) == k


def test_every_kth_line_keeps_the_lines_numbered_by_multiples_of_k():
    ring = np.tile(np.arange(128), 7)
    m = every_kth_line(ring, 32)
    assert m.sum() == 32 * 7 and set(ring[m].tolist()) == set(range(0, 128, 4))
    assert every_kth_line(np.repeat(np.arange(32), 5), 32) is None  # within the cap: every line
    assert every_kth_line(None, 32) is None and every_kth_line(ring, None) is None
