"""KITTI pose files and the LiDAR relative pose through ``Tr``."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pgnss_graph.datasets.kitti import lidar_relative_pose, read_kitti_poses, se3_from_row
from pgnss_graph.errors import InputFileError


def _pose(rotvec, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.from_rotvec(rotvec).as_matrix(), t
    return T


def test_poses_read_back(tmp_path):
    rng = np.random.default_rng(0)
    P = [_pose(rng.normal(0, 0.5, 3), rng.normal(0, 10, 3)) for _ in range(4)]
    f = tmp_path / "00.txt"
    f.write_text("\n".join(" ".join(f"{v:.12e}" for v in T[:3].ravel()) for T in P) + "\n\n")
    got = read_kitti_poses(f)
    assert got.shape == (4, 4, 4) and np.allclose(got, np.array(P), atol=1e-12)


@pytest.mark.parametrize("lines, match, line", [
    (["1 0 0 0 0 1 0 0 0 0 1 0", "1 0 0 0 0 1 0 0 0 0 1"], "11 values", 2),
    (["1 0 0 0 0 1 0 0 0 0 1 zero"], "not a number", 1),
    (["1 0 0 0 0 1 0 0 0 0 1 nan"], "non-finite", 1),
])
def test_bad_rows_name_file_and_line(tmp_path, lines, match, line):
    f = tmp_path / "gt.txt"
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputFileError, match=match) as e:
        read_kitti_poses(f)
    assert e.value.path == f and e.value.line == line and f"{f}:{line}" in str(e.value)


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(InputFileError, match="not found"):
        read_kitti_poses(tmp_path / "absent.txt")
    (tmp_path / "empty.txt").write_text("\n")
    with pytest.raises(InputFileError, match="no poses"):
        read_kitti_poses(tmp_path / "empty.txt")
    with pytest.raises(ValueError, match="12 finite values"):
        se3_from_row([1.0] * 11)


def test_lidar_relative_pose_is_the_camera_motion_seen_from_the_lidar():
    # a camera moving 1 m along its z (forward) and a LiDAR whose x is the camera's z
    Tr = se3_from_row([0, -1, 0, 0.1, 0, 0, -1, -0.05, 1, 0, 0, -0.3])  # velo -> cam
    Ti = _pose([0, 0.2, 0], [3, 0, 7])
    Tj = Ti @ _pose([0, 0, 0], [0, 0, 1.0])
    T = lidar_relative_pose(Ti, Tj, Tr)
    assert np.allclose(T, np.linalg.inv(Tr) @ np.linalg.inv(Ti) @ Tj @ Tr)
    assert np.allclose(T[:3, 3], [1.0, 0.0, 0.0]) and np.allclose(T[:3, :3], np.eye(3))
    # a point fixed in the world has consistent LiDAR coordinates at i and j
    pw = np.array([10.0, 1.0, 20.0, 1.0])
    p_vi = np.linalg.inv(Ti @ Tr) @ pw
    p_vj = np.linalg.inv(Tj @ Tr) @ pw
    assert np.allclose(T @ p_vj, p_vi)
