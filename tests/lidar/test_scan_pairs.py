"""Registration of two real KITTI 00 scan pairs against the ground truth, and where the true
error falls in the ellipsoid predicted by the feature covariance.

Data: ../shared/data/kitti00-scan-pairs-gt (PROVENANCE.md there): scans 94/95 and 198/199 of
KITTI odometry sequence 00, cam0 ground-truth poses of the whole sequence, and the sequence's
velo -> cam0 transform ``Tr`` quoted in the provenance text. The true relative LiDAR pose is
Tr^-1 T_cam(i)^-1 T_cam(j) Tr, computed here with plain matrices.
"""

import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from pgnss_graph.datasets.kitti import lidar_relative_pose, read_kitti_poses, se3_from_row
from pgnss_graph.datasets.lidar_files import iter_kitti_bins
from pgnss_graph.lidar.features import extract_features, feature_covariance
from pgnss_graph.lidar.odometry import OdometrySettings, run_kiss_icp
from pgnss_graph.lidar.registration import register_pair
from tests.conftest import data_path

pytestmark = pytest.mark.realdata

PAIRS = [(94, 95), (198, 199)]


@pytest.fixture(scope="module")
def kitti00():
    d = data_path("kitti00-scan-pairs-gt")
    text = (d / "PROVENANCE.md").read_text()
    # the 12 values of Tr follow the words "`Tr` (velo→cam0) row" in a code span
    m = re.search(r"`Tr` \(velo→cam0\) row\s*`([^`]+)`", text)
    assert m, f"{d / 'PROVENANCE.md'}: the Tr row is no longer where this test expects it"
    Tr = np.eye(4)
    Tr[:3, :4] = np.array(m.group(1).split(), float).reshape(3, 4)
    # ground truth read independently of pgnss_graph.datasets.kitti
    rows = np.loadtxt(d / "KITTI_00_gt.txt")
    gt = np.tile(np.eye(4), (len(rows), 1, 1))
    gt[:, :3, :4] = rows.reshape(-1, 3, 4)
    files = sorted((d / "velodyne").glob("*.bin"))
    frames = dict(zip((int(f.stem) for f in files), iter_kitti_bins(d / "velodyne")))
    truth = {(i, j): np.linalg.inv(Tr) @ np.linalg.inv(gt[i]) @ gt[j] @ Tr for i, j in PAIRS}
    return d, Tr, frames, truth


def _errors(T_est, T_true):
    E = np.linalg.inv(T_true) @ T_est
    return E[:3, 3], np.degrees(np.linalg.norm(Rotation.from_matrix(E[:3, :3]).as_rotvec()))


def test_kitti_ground_truth_reader_and_lidar_transform(kitti00):
    d, Tr, _, truth = kitti00
    gt = read_kitti_poses(d / "KITTI_00_gt.txt")
    assert gt.shape == (4541, 4, 4)
    from examples.kitti_scan_pairs import TR_00  # the example's copy of Tr is the provenance's

    assert np.array_equal(se3_from_row(TR_00.split()), Tr)
    for (i, j), T in truth.items():
        assert np.allclose(lidar_relative_pose(gt[i], gt[j], Tr), T, atol=1e-12)
        # a car between consecutive 10 Hz frames: about half a metre forward (LiDAR x)
        assert 0.3 < T[0, 3] < 0.7 and abs(T[1, 3]) < 0.1


@pytest.mark.parametrize("pair", PAIRS)
def test_point_to_plane_registration_matches_the_ground_truth(kitti00, pair):
    _, _, frames, truth = kitti00
    i, j = pair
    reg = register_pair(frames[j].points, frames[i].points)
    e_t, e_r = _errors(reg.T_target_source, truth[pair])
    print(f"{i}->{j} point-to-plane: error {100 * np.linalg.norm(e_t):.2f} cm, {e_r:.4f} deg, "
          f"fitness {reg.fitness:.3f}")
    assert np.linalg.norm(e_t) < 0.05 and e_r < 0.1
    assert reg.fitness > 0.5


@pytest.mark.parametrize("pair", PAIRS)
def test_kiss_icp_on_a_pair_is_close_to_the_ground_truth(kitti00, pair):
    """KISS-ICP is made for sequences; on a two-frame map it meets 5 cm but not 0.1 deg on
    198->199 (0.13 deg measured), which is why pairs use register_pair. Bound: 0.2 deg."""
    _, _, frames, truth = kitti00
    i, j = pair
    fp = run_kiss_icp([frames[i], frames[j]], OdometrySettings(deskew=False))
    assert len(fp) == 2
    e_t, e_r = _errors(np.linalg.inv(fp.T_odom_lidar[0]) @ fp.T_odom_lidar[1], truth[pair])
    print(f"{i}->{j} KISS-ICP: error {100 * np.linalg.norm(e_t):.2f} cm, {e_r:.4f} deg")
    assert np.linalg.norm(e_t) < 0.05 and e_r < 0.2


@pytest.mark.parametrize("pair", PAIRS)
def test_true_error_against_the_predicted_feature_ellipsoid(kitti00, pair):
    """Squared Mahalanobis distance of the true translation error under the (uncalibrated)
    feature covariance of the registered scan, against the chi-square(3) 95 % quantile. Only its
    finiteness is asserted: with two pairs, consistency cannot be tested; the value is reported."""
    _, _, frames, truth = kitti00
    i, j = pair
    reg = register_pair(frames[j].points, frames[i].points)
    e_t, _ = _errors(reg.T_target_source, truth[pair])  # in scan j's frame
    f = extract_features(frames[j].points)
    C = feature_covariance(f)  # scan j's frame
    assert len(f) > 100 and np.all(np.isfinite(C)) and np.all(np.linalg.eigvalsh(C) > 0)
    d2 = float(e_t @ np.linalg.solve(C, e_t))
    q = chi2.ppf(0.95, 3)
    print(f"{i}->{j}: error {np.round(100 * e_t, 2)} cm, predicted sigma {np.round(100 * np.sqrt(np.diag(C)), 2)} cm, "
          f"d2 = {d2:.2f}, chi2(3) 95 % = {q:.2f}, d2 / q = {d2 / q:.2f} "
          f"({'inside' if d2 <= q else 'outside'} the 95 % ellipsoid)")
    assert np.isfinite(d2) and d2 >= 0 and np.isfinite(d2 / q)


@pytest.mark.parametrize("pair", PAIRS)
def test_the_frame_budget_costs_little_on_real_64_beam_frames(kitti00, pair):
    """KISS-ICP on the HDL-64 pairs with the default per-frame budget (32,768 points: every 4th
    return of these ~120,000-point frames, lidar/budget.py) and without: both within the
    pair test's bounds against the ground truth, and the budget costs at most 2 cm."""
    _, _, frames, truth = kitti00
    i, j = pair
    errs = {}
    for name, budget in (("full", None), ("budget", OdometrySettings().max_points_per_frame)):
        fp = run_kiss_icp([frames[i], frames[j]], OdometrySettings(deskew=False, max_points_per_frame=budget))
        e_t, e_r = _errors(np.linalg.inv(fp.T_odom_lidar[0]) @ fp.T_odom_lidar[1], truth[pair])
        errs[name] = (float(np.linalg.norm(e_t)), e_r)
        print(f"{i}->{j} KISS-ICP {name}: {len(frames[j].points)} points, error {100 * errs[name][0]:.2f} cm, "
              f"{errs[name][1]:.4f} deg")
        assert errs[name][0] < 0.05 and errs[name][1] < 0.2
    assert errs["budget"][0] <= errs["full"][0] + 0.02
