"""Register the two real KITTI 00 scan pairs and compare with the ground truth and the feature covariance.

Reads ``../shared/data/kitti00-scan-pairs-gt/`` (scans 94/95 and 198/199 of KITTI odometry
sequence 00, the sequence's cam0 ground-truth poses; see its PROVENANCE.md). For each pair and
each registration method (point-to-plane ICP, :func:`pgnss_graph.lidar.registration.register_pair`;
KISS-ICP with deskew off, :func:`pgnss_graph.lidar.odometry.run_kiss_icp`) it prints the
registered and the true relative LiDAR pose, the error, the position sigma predicted by the
feature covariance (Shetty eq. 14, uncalibrated, of the source scan's features), the squared
Mahalanobis distance of the translation error against it and whether the error lies inside the
predicted 95 % ellipsoid (chi-square, 3 degrees of freedom); and the same in 6 degrees of
freedom with the rotation block of the odometry covariance model (``OdometrySettings``).

Usage:  .venv/bin/python examples/kitti_scan_pairs.py [DATA_DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from pgnss_graph.datasets.kitti import lidar_relative_pose, read_kitti_poses, se3_from_row
from pgnss_graph.datasets.lidar_files import iter_kitti_bins
from pgnss_graph.lidar.features import extract_features, feature_covariance
from pgnss_graph.lidar.odometry import OdometrySettings, run_kiss_icp
from pgnss_graph.lidar.registration import register_pair

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = ROOT / ".." / "shared" / "data" / "kitti00-scan-pairs-gt"
PAIRS = ((94, 95), (198, 199))
# velo -> cam0 of KITTI odometry sequence 00 (``Tr`` of its calib.txt), as quoted in PROVENANCE.md
TR_00 = ("4.276802e-04 -9.999673e-01 -8.084491e-03 -1.198459e-02 -7.210623e-03 8.081198e-03 "
         "-9.999413e-01 -5.403984e-02 9.999738e-01 4.859485e-04 -7.206943e-03 -2.921968e-01")


def pose_error(T_est: np.ndarray, T_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rotation vector rad, translation m) of T_true^-1 T_est (in the frame of the later scan)."""
    E = np.linalg.inv(T_true) @ T_est
    return Rotation.from_matrix(E[:3, :3]).as_rotvec(), E[:3, 3]


def evaluate(T_est: np.ndarray, T_true: np.ndarray, cov_t: np.ndarray, odo: OdometrySettings) -> dict:
    """Errors and Mahalanobis distances of one registered pair."""
    e_rot, e_t = pose_error(T_est, T_true)
    d = float(np.linalg.norm(T_est[:3, 3]))
    sr = odo.rot_floor_rad + odo.rot_per_m * d
    st = odo.trans_floor_m + odo.trans_per_m * d
    cov6 = np.zeros((6, 6))
    cov6[:3, :3] = np.eye(3) * sr ** 2
    cov6[3:, 3:] = cov_t
    e6 = np.concatenate([e_rot, e_t])
    return {
        "err_t_m": float(np.linalg.norm(e_t)), "err_rot_deg": float(np.degrees(np.linalg.norm(e_rot))),
        "sigma_m": np.sqrt(np.diag(cov_t)),
        "d2_3": float(e_t @ np.linalg.solve(cov_t, e_t)),
        "d2_6": float(e6 @ np.linalg.solve(cov6, e6)),
        "d2_cfg": float(np.sum(e6 ** 2 / np.array([sr, sr, sr, st, st, st]) ** 2)),
    }


def load_pairs(data: Path):
    """[(i, j, scan_i (n, 3), scan_j (m, 3), frame_i, frame_j, T_true_vi_vj)] of the scan pairs."""
    files = sorted((data / "velodyne").glob("*.bin"))
    frames = dict(zip((int(f.stem) for f in files), iter_kitti_bins(data / "velodyne")))
    gt = read_kitti_poses(data / "KITTI_00_gt.txt")
    Tr = se3_from_row(TR_00.split())
    out = []
    for i, j in PAIRS:
        if i not in frames or j not in frames:
            raise SystemExit(f"{data / 'velodyne'}: scans {i:06d}.bin and {j:06d}.bin are needed")
        out.append((i, j, frames[i].points, frames[j].points, frames[i], frames[j],
                    lidar_relative_pose(gt[i], gt[j], Tr)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", default=str(DEFAULT_DATA))
    a = ap.parse_args(argv)
    data = Path(a.data)
    if not data.exists():
        print(f"{data}: data folder not found", file=sys.stderr)
        return 1
    odo = OdometrySettings(deskew=False)
    q3, q6 = chi2.ppf(0.95, 3), chi2.ppf(0.95, 6)
    head = (f"{'pair':>9} {'method':>8} | {'t registered (m)':>24} {'rot':>6} | {'t truth (m)':>24} {'rot':>6} | "
            f"{'err t':>6} {'err rot':>7} | {'sigma feat. x,y,z (cm)':>22} | {'d2 (3)':>8} {'in95':>4} | "
            f"{'d2 (6)':>8} {'in95':>4} | {'d2 cfg6':>7} {'in95':>4}")
    print(f"95 % quantiles: chi2(3) = {q3:.2f}, chi2(6) = {q6:.2f}; rot in deg, errors in cm / deg")
    print(head)
    print("-" * len(head))
    for i, j, scan_i, scan_j, fr_i, fr_j, T_true in load_pairs(data):
        cov_t = feature_covariance(extract_features(scan_j))
        reg = register_pair(scan_j, scan_i)
        fp = run_kiss_icp([fr_i, fr_j], odo)
        T_kiss = np.linalg.inv(fp.T_odom_lidar[0]) @ fp.T_odom_lidar[1]
        rot_true = np.degrees(np.linalg.norm(Rotation.from_matrix(T_true[:3, :3]).as_rotvec()))
        for name, T in (("p2plane", reg.T_target_source), ("kiss", T_kiss)):
            r = evaluate(T, T_true, cov_t, odo)
            rot = np.degrees(np.linalg.norm(Rotation.from_matrix(T[:3, :3]).as_rotvec()))
            tt = ", ".join(f"{v:7.4f}" for v in T[:3, 3])
            tg = ", ".join(f"{v:7.4f}" for v in T_true[:3, 3])
            sg = ", ".join(f"{100 * v:6.2f}" for v in r["sigma_m"])
            print(f"{i:>4}->{j:<4} {name:>8} | {tt:>24} {rot:6.3f} | {tg:>24} {rot_true:6.3f} | "
                  f"{100 * r['err_t_m']:6.2f} {r['err_rot_deg']:7.4f} | {sg:>22} | "
                  f"{r['d2_3']:8.2f} {'yes' if r['d2_3'] <= q3 else 'no':>4} | "
                  f"{r['d2_6']:8.2f} {'yes' if r['d2_6'] <= q6 else 'no':>4} | "
                  f"{r['d2_cfg']:7.3f} {'yes' if r['d2_cfg'] <= q6 else 'no':>4}")
    print("d2 (3): translation error vs the feature covariance of the later scan (uncalibrated eq. 14);")
    print("d2 (6): [rotation, translation] vs blockdiag(OdometrySettings rotation sigma^2, feature covariance);")
    print("d2 cfg6: the same vs the OdometrySettings covariance model alone (deskew off, defaults).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
