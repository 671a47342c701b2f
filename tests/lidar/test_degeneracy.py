"""Registration constraint from a scan's planes: the information against numerical derivatives,
degenerate constructed scenes (a corridor with no cross structure, an open plane, an open plane
with one small wall), its transport into the body frame of a relative pose, and real KITTI scans."""

import gtsam
import numpy as np
import pytest

from pgnss_graph.datasets.lidar_files import iter_kitti_bins
from pgnss_graph.lidar.degeneracy import (RegistrationConstraint, plane_normals, point_to_plane_information,
                                          translation_information)
from pgnss_graph.lidar.odometry import FramePoses, KissIcpOdometry, OdometrySettings, relative_pose
from tests.conftest import data_path
from tests.lidar.scenes import Plane, cast, rotation
from tests.lidar.test_odometry import T0_GPS, _frame

S = OdometrySettings()


def _rect(normal, offset, lo, hi):
    return Plane(np.asarray(normal, float), float(offset), np.asarray(lo, float), np.asarray(hi, float))


def corridor(cross: bool = False, half_width: float = 5.0, height: float = 1.8) -> list[Plane]:
    """Ground and two long walls y = +-half_width along x (150 m): nothing across x, unless
    ``cross`` adds two walls across the corridor's ends."""
    big = 1e3
    planes = [_rect([0, 0, -1], height, [-big, -half_width, -height], [big, half_width, -height]),
              _rect([0, 1, 0], half_width, [-75, half_width, -height], [75, half_width, 12]),
              _rect([0, -1, 0], half_width, [-75, -half_width, -height], [75, -half_width, 12])]
    if cross:
        planes += [_rect([1, 0, 0], 20.0, [20, -half_width, -height], [20, half_width, 12]),
                   _rect([-1, 0, 0], 25.0, [-25, -half_width, -height], [-25, half_width, 12])]
    return planes


def open_plane(height: float = 1.8) -> list[Plane]:
    return [_rect([0, 0, -1], height, [-1e3, -1e3, -height], [1e3, 1e3, -height])]


def constraint_of(planes, n_rings=16, noise_m=0.01) -> RegistrationConstraint:
    """Through KISS-ICP's own path: register the cast scan, take the frame's information."""
    odo = KissIcpOdometry(OdometrySettings(deskew=False, min_points=100))
    scan = cast(planes, n_rings=n_rings, n_cols=1024, el_min_deg=-15.0, el_max_deg=15.0, noise_m=noise_m)
    assert odo.register(_frame(0, scan.points), 0) is not None
    rc = odo.poses.constraint(0)
    assert rc is not None and rc.n_planar > 0
    return rc


def sigmas(rc: RegistrationConstraint):
    cov = rc.covariance_6x6(S.information_sigma_m, S.max_frame_sigma_m, S.max_frame_sigma_rad, S.degenerate_below,
                            S.min_support, S.free_sigma_m)
    w, v = np.linalg.eigh(cov[3:, 3:])
    return cov, np.sqrt(w), v


def test_information_is_the_gauss_newton_product_of_numerical_jacobians():
    rng = np.random.default_rng(3)
    p = rng.uniform(-20, 20, (50, 3))
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    # residual of each point-to-plane pair after a right perturbation xi of the scan pose
    def r(xi):
        T = gtsam.Pose3.Expmap(xi)
        return np.einsum("ij,ij->i", n, np.array([T.transformFrom(q) for q in p]) - p)
    eps = 1e-6
    J = np.column_stack([(r(eps * e) - r(-eps * e)) / (2 * eps) for e in np.eye(6)])
    assert np.allclose(point_to_plane_information(p, n), J.T @ J / len(p), atol=1e-6)


def test_normals_of_an_explicit_plane_and_clutter_rejected():
    rng = np.random.default_rng(0)
    u, v = rng.uniform(-10, 10, (2, 3000))
    normal = np.array([1.0, 2.0, 2.0]) / 3.0
    a = np.cross(normal, [0, 0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    plane = u[:, None] * a + v[:, None] * b + 4.0 * normal
    clutter = rng.uniform(-10, 10, (3000, 3)) + np.array([40.0, 0, 0])  # a "tree": no plane
    cloud = np.vstack([plane, clutter])
    nrm, ok = plane_normals(cloud, cloud[::10], k=10)
    on_plane = np.arange(0, len(cloud), 10) < len(plane)
    assert ok[on_plane].mean() > 0.95 and ok[~on_plane].mean() < 0.1  # 10 random points can look flat
    assert np.all(np.abs(np.abs(nrm[ok & on_plane] @ normal) - 1) < 1e-6)


def test_a_corridor_leaves_its_axis_to_the_gnss():
    rc = constraint_of(corridor())
    _, sig, v = sigmas(rc)
    assert sig[-1] >= 10 * sig[0]  # the weak direction at least 10x the strong one
    assert abs(v[0, -1]) > 0.99  # ... and it is the corridor's axis (LiDAR x)
    assert rc.degeneracy < S.degenerate_below
    assert sig[-1] >= S.free_sigma_m  # no information there: not a 2 m sigma summed over frames
    assert sig[1] < 0.1  # across the corridor and in height the scan does constrain


def test_a_sparse_scene_is_free_where_few_points_constrain_it():
    """An open plane with one small wall (a parked bus, 6 x 3 m at 10 m): its share of the
    information along x is above ``degenerate_below`` but worth only a few planar points, so x
    stays free; the support test alone decides it (the share alone would call x constrained,
    at centimetres)."""
    bus = _rect([-1, 0, 0], -10.0, [10.0, -3.0, -1.8], [10.0, 3.0, 1.2])
    rc = constraint_of(open_plane() + [bus])
    w = np.linalg.eigvalsh(translation_information(rc.information_6x6))
    assert w[1] / w[-1] > S.degenerate_below  # the share passes ...
    assert w[1] * rc.n_planar < S.min_support  # ... the support does not
    weak_share = rc.weak_directions(S.degenerate_below, 0.0)
    weak = rc.weak_directions(S.degenerate_below, S.min_support)
    assert weak.shape[1] == weak_share.shape[1] + 1 == 2
    _, sig, _ = sigmas(rc)
    assert sig[1] >= S.free_sigma_m and sig[0] < 0.1  # both horizontal directions free, height known
    # unknown support (a recording without it): the share alone
    unknown = RegistrationConstraint(rc.information_6x6, -1)
    assert unknown.weak_directions(S.degenerate_below, S.min_support).shape[1] == 1


def test_cross_walls_constrain_the_corridor():
    rc = constraint_of(corridor(cross=True))
    _, sig, _ = sigmas(rc)
    assert sig[-1] < 3 * sig[0] and rc.degeneracy > 0.05
    assert rc.weak_directions(S.degenerate_below, S.min_support).shape[1] == 0


def test_an_open_plane_leaves_horizontal_motion_and_heading_open():
    rc = constraint_of(open_plane())
    cov, sig, v = sigmas(rc)
    assert sig[1] >= 10 * sig[0] and sig[2] >= 10 * sig[0]
    assert abs(v[2, 0]) > 0.99  # only z (the plane's normal) is known
    sr = np.sqrt(np.diag(cov[:3, :3]))
    assert sr[2] >= 10 * max(sr[0], sr[1])  # heading open, roll and pitch known
    assert rc.degeneracy < S.degenerate_below


def test_relative_pose_carries_the_weak_direction_into_the_body_frame():
    """A corridor along the LiDAR's x with the LiDAR yawed 90 deg on the body: the weak
    direction of the relative pose is the body's y axis, and it grows with the frames."""
    rc = constraint_of(corridor())
    n = 11
    t = T0_GPS + 0.1 * np.arange(n)
    T = np.array([np.eye(4) for _ in range(n)])
    T[:, 0, 3] = 0.8 * np.arange(n)  # 8 m/s along the corridor
    fp = FramePoses(t, T, information_6x6=np.repeat(rc.information_6x6[None], n, axis=0),
                    n_planar=np.full(n, rc.n_planar))
    T_bl = gtsam.Pose3(gtsam.Rot3(rotation([0, 0, 1], np.pi / 2)), gtsam.Point3(0.5, 0.0, 1.5))
    r5 = relative_pose(fp, T_bl, 0, float(t[0]), 1, float(t[5]), S)
    r10 = relative_pose(fp, T_bl, 0, float(t[0]), 1, float(t[10]), S)
    w, v = np.linalg.eigh(r10.covariance_6x6[3:, 3:])
    assert abs(v[1, -1]) > 0.99 and np.sqrt(w[-1]) >= 4 * np.sqrt(w[0])  # the distance part is isotropic
    assert r10.covariance_6x6[4, 4] > 1.8 * r5.covariance_6x6[4, 4]  # 10 frames vs 5
    assert r10.degeneracy == pytest.approx(rc.degeneracy) and r10.free_frames == 10 and r10.degenerate
    # the distance model alone (information off) is isotropic
    r_off = relative_pose(fp, T_bl, 0, float(t[0]), 1, float(t[10]), S.model_copy(update={"information_sigma_m": 0}))
    assert np.allclose(np.diag(r_off.covariance_6x6)[3:], r_off.covariance_6x6[3, 3])


@pytest.mark.realdata
def test_real_kitti_scans_are_well_constrained():
    frames = list(iter_kitti_bins(data_path("kitti-6-frames")))
    odo = KissIcpOdometry(OdometrySettings(deskew=False))
    for i, fr in enumerate(frames):
        odo.register(fr, i)
    deg = odo.poses.degeneracy
    assert len(deg) == len(frames) and np.all(deg > S.degenerate_below)
    for i in range(len(odo.poses)):
        rc = odo.poses.constraint(i)
        _, sig, _ = sigmas(rc)
        assert sig[-1] < 0.05  # cm per frame, not a free direction
        assert rc.weak_directions(S.degenerate_below, S.min_support).shape[1] == 0


def test_a_match_in_a_corridor_is_freed_along_the_corridor_only():
    from pgnss_graph.navigation.matching import PriorMatch, free_degenerate_directions, scan_free_directions

    rc = constraint_of(corridor())
    # matched 7 m along the street and 0.4 m across it from where the guess put it
    pm = PriorMatch(3, True, "", np.zeros(3), np.eye(3), np.eye(3), np.zeros(3), 0.9, 0.1, 0.0, 500)
    R = rotation([0, 0, 1], np.radians(30.0))  # the LiDAR's x axis 30 deg north of east
    axis = R[:, 0]
    across = R[:, 1]
    pm.p_body_enu_m = pm.guess_enu_m + 7.0 * axis + 0.4 * across
    free = scan_free_directions(rc, R, S.degenerate_below, S.min_support)
    assert free.shape == (3, 1) and abs(free[:, 0] @ axis) > 0.99
    out = free_degenerate_directions(pm, free, S.free_sigma_m)
    assert np.sqrt(axis @ out.cov_enu_m2 @ axis) > 0.99 * S.free_sigma_m  # free along the street
    assert across @ out.cov_enu_m2 @ across == pytest.approx(1.0, abs=0.05)  # kept across it
    assert out.cov_enu_m2[2, 2] < 0.01 * (axis @ out.cov_enu_m2 @ axis) and "free" in out.reason
    # along the street the match keeps the guess (what ICP slid there is arbitrary), across it the match
    d = out.p_body_enu_m - pm.guess_enu_m
    assert abs(d @ axis) < 0.05 and d @ across == pytest.approx(0.4, abs=0.05)
    well = scan_free_directions(constraint_of(corridor(cross=True)), R, S.degenerate_below, S.min_support)
    assert well is None and free_degenerate_directions(pm, well) is pm
