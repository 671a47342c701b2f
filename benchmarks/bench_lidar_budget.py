"""Per-frame LiDAR budget benchmark (issue 17): the front end on a dense LiDAR with and without
the per-frame point budget (``lidar/budget.py``), time and accuracy, on one core.

The data set: a scenario of the family (default ``family_supertall``: 64 beams over +-22.5 deg,
1024 columns), the whole drive (the family member's own data set), or cut to ``--seconds``.
For each decimation (none; the point budget of 32,768 points alone; the point budget with the
line caps of the wall detection and the feature selection, 32 lines; and with the odometry's
range on a thinned frame, out to where its kept columns are one voxel apart: the default,
``lidar/budget.py``) the navigator's live
LiDAR runs over the same frames:

- odometry: KISS-ICP (deskewed) and its point-to-plane information, every frame;
- perception frame: wall detection, features and the match's scan grid of the frame
  (``LiveLidar.at_epoch``), every ``--perception-every``-th frame;
- front end = the median odometry + the median perception frame (the issue's bound: <= 100 ms);
- one scan-to-model match every ``--match-every``-th perception frame, from the true pose moved
  2 m (bound: <= 150 ms median);
- accuracy against the truth: the per-frame relative translation error of the odometry, and the
  match's horizontal error.

The whole drive, not its start: KISS-ICP's cost grows with the local map and the motion (on
``family_supertall`` 29 ms a registration in the first 15 s, 61 ms after), so the 20 s cut this
benchmark used before gave the odometry at half its cost over the drive.

The baseline, measured in the same run, is the run without any decimation; ratios are against
it. The configurations take turns frame by frame (a shared machine's speed drifts during a run);
each then finds the caches holding the others' maps and points, which was not measured to cost
(the last row's odometry: 50.1 ms in the three-row run, 54.6 ms alone, runs minutes apart).
``--rows 3`` runs one configuration alone, as the navigator runs it.

Usage:  OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_lidar_budget.py [--scenario NAME] [--seconds S]
            [--frames N] [--perception-every K] [--match-every K] [--rows 0 1 2 3]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np


def _pose_at(tum: np.ndarray, t: float) -> np.ndarray:
    """(4, 4) true body pose in ENU at time t, interpolated (the truth is at the LiDAR's 10 Hz
    and a frame's reference time is mid-sweep: the nearest sample is 5 cm of time away)."""
    from scipy.spatial.transform import Rotation, Slerp

    j = int(np.clip(np.searchsorted(tum[:, 0], t) - 1, 0, len(tum) - 2))
    a = float(np.clip((t - tum[j, 0]) / (tum[j + 1, 0] - tum[j, 0]), 0.0, 1.0))
    T = np.eye(4)
    T[:3, :3] = Slerp([0.0, 1.0], Rotation.from_quat(tum[j:j + 2, 4:8]))([a]).as_matrix()[0]
    T[:3, 3] = (1 - a) * tum[j, 1:4] + a * tum[j + 1, 1:4]
    return T


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="family_supertall")
    ap.add_argument("--seconds", type=float, default=None, help="cut the drive (default: the whole drive)")
    ap.add_argument("--frames", type=int, default=None, help="at most this many frames (default: all)")
    ap.add_argument("--perception-every", type=int, default=3)
    ap.add_argument("--match-every", type=int, default=10, help="one match every K perception frames")
    ap.add_argument("--rows", type=int, nargs="+", default=[0, 1, 2, 3],
                    help="which decimations to run (0 none, 1 the point budget, 2 + the line caps, 3 + the "
                         "odometry's range on a thinned frame: the default); one alone "
                         "runs as the navigator does, with no other configuration's maps in the caches")
    a = ap.parse_args()

    import gtsam

    import pgnss_graph as pg
    from pgnss_graph.config import RunConfig
    from pgnss_graph.lidar.budget import DEFAULT_MAX_POINTS, thin_frame
    from pgnss_graph.lidar.features import FeatureSettings
    from pgnss_graph.lidar.odometry import OdometrySettings
    from pgnss_graph.navigation.lidar import LidarProducts, LiveLidar
    from pgnss_graph.navigation.matching import CityModelMatcher
    from pgnss_graph.perception.segmentation import SegmentationConfig
    from pgnss_graph.perception.surfaces import SurfaceConfig
    from pgnss_graph.pipeline.dataset import cache_dir
    from pgnss_graph.sim.scenario import builtin_or_path, load_scenario, scenario_to_yaml

    sc = load_scenario(builtin_or_path(a.scenario))
    if a.seconds is None:  # the whole drive: the scenario file itself (the family member's data set)
        sc_file = builtin_or_path(a.scenario)
    else:
        sc.vehicle.duration_s = a.seconds
        folder = cache_dir() / "bench"
        folder.mkdir(parents=True, exist_ok=True)
        sc_file = folder / f"{sc.name}-{a.seconds:g}s.yaml"
        sc_file.write_text(scenario_to_yaml(sc))
    cfg = RunConfig.model_validate({"name": Path(sc_file).stem, "methods": [],
                                    "dataset": {"kind": "simulated", "scenario": str(sc_file)}})
    t0 = time.perf_counter()
    ds = pg.load_dataset(cfg)
    print(f"{sc.name}: {sc.lidar.n_beams} beams x {sc.lidar.columns} columns, {sc.vehicle.duration_s:g} s "
          f"(data set ready in {time.perf_counter() - t0:.0f} s)", flush=True)
    tum = np.loadtxt(Path(ds.data.sim_dir) / "truth.tum")
    T_bl = ds.data.T_body_lidar
    matcher = CityModelMatcher(ds.footprints, T_bl)

    rows = []
    # (name, point budget, line cap of the walls and the features, the odometry's range rule on a thinned frame)
    gap = OdometrySettings().thinned_gap_voxels
    configs = (("no decimation (baseline)", None, None, None),
               (f"{DEFAULT_MAX_POINTS} points", DEFAULT_MAX_POINTS, None, None),
               (f"{DEFAULT_MAX_POINTS} points + 32 lines", DEFAULT_MAX_POINTS, 32, None),
               (f"+ odometry range ({gap:g} voxel gap)", DEFAULT_MAX_POINTS, 32, gap))
    configs = tuple(configs[k] for k in a.rows)
    lives = [LiveLidar(T_bl, OdometrySettings(max_points_per_frame=budget, thinned_gap_voxels=odo_gap),
                       LidarProducts(walls=True, scan=True), feature_settings=FeatureSettings(max_lines=lines),
                       perception_configs=(SegmentationConfig(max_lines=lines), SurfaceConfig()))
             for _, budget, lines, odo_gap in configs]
    stats = [{"odo": [], "front": [], "per": [], "match": [], "err": [], "pts": [], "walls": [], "sig": []}
             for _ in configs]
    n_frames = n_points = n_per = 0
    # the configurations take turns frame by frame, so a change in the machine's speed during the
    # run (a shared VM's CPU varies by a third) reaches both alike and the ratios stay fair
    for i, ev in enumerate(ds.data.lidar_events()):
        if a.frames is not None and i >= a.frames:
            break
        n_frames, n_points = n_frames + 1, n_points + len(ev.frame.points)
        perceive = i % a.perception_every == 0
        n_per += perceive
        for (_name, budget, _lines, _range), live, st in zip(configs, lives, stats):
            t1 = time.perf_counter()
            live.on_frame(ev)
            t2 = time.perf_counter()
            st["odo"].append(t2 - t1)
            if not perceive:
                continue
            le = live.at_epoch(ev.t_s)
            t3 = time.perf_counter()
            if le is None:
                continue
            st["per"].append(t3 - t2)
            st["front"].append(t3 - t1)
            st["pts"].append(len(thin_frame(ev.frame, budget).points))  # what the front end saw
            st["walls"].append(len(le.walls.walls) if le.walls is not None else 0)
            if (n_per - 1) % a.match_every == 0:
                T_true = _pose_at(tum, le.t_ref_s)
                guess = T_true.copy()
                guess[:2, 3] += [1.5, -1.3]  # 2 m off, as a prediction is
                t4 = time.perf_counter()
                pm = matcher.match(i, le, np.eye(4), gtsam.Pose3(guess))
                st["match"].append(time.perf_counter() - t4)
                if pm is not None and pm.ok:
                    st["err"].append(float(np.linalg.norm(pm.p_body_enu_m[:2] - T_true[:2, 3])))
                    st["sig"].append(float(np.sqrt(np.trace(pm.cov_enu_m2[:2, :2]))))
        if i % 100 == 99:
            print(f"  {i + 1} frames", flush=True)
    print(f"{n_frames} frames of {n_points / max(n_frames, 1):.0f} points; the perception frame on {n_per} "
          f"(every {a.perception_every}), a match on every {a.match_every}th of those")
    for (name, _budget, _lines, _range), live, st in zip(configs, lives, stats):
        odo_s, per_s, match_s, match_err, pts = st["odo"], st["per"], st["match"], st["err"], st["pts"]
        walls, sig = np.mean(st["walls"]), (float(np.median(st["sig"])) if st["sig"] else float("nan"))
        # odometry accuracy: consecutive registered frames against the truth
        P = live.poses.T_odom_lidar
        ts = live.poses.t_s
        errs = []
        for k in range(1, len(ts)):
            est = np.linalg.inv(P[k - 1]) @ P[k]
            tru = np.linalg.inv(_pose_at(tum, ts[k - 1]) @ T_bl) @ (_pose_at(tum, ts[k]) @ T_bl)
            errs.append(float(np.linalg.norm((np.linalg.inv(tru) @ est)[:3, 3])))
        errs = np.array(errs)
        front = np.array(st["front"])  # the frames with a perception frame: odometry + perception
        rows.append((name, float(np.mean(pts)), 1e3 * np.median(odo_s), 1e3 * np.median(per_s), 1e3 * np.median(front),
                     1e3 * np.median(match_s) if match_s else float("nan"), 100 * np.median(errs),
                     100 * np.percentile(errs, 95), float(np.median(match_err)) if match_err else float("nan"),
                     f"{len(match_err)}/{len(match_s)}", walls, sig))
    # the ratios are against the baseline when it ran (else against the first row run)
    base = rows[0]
    print(f"\n{'':32s} {'points':>7s} {'odometry':>9s} {'percept.':>9s} {'front end':>10s} {'ratio':>6s} "
          f"{'match':>7s} {'ratio':>6s} {'odo err':>8s} {'p95':>6s} {'match err':>9s} {'accepted':>8s}")
    print(f"{'':32s} {'':>7s} {'ms':>9s} {'ms':>9s} {'ms':>10s} {'':>6s} {'ms':>7s} {'':>6s} {'cm':>8s} {'cm':>6s} "
          f"{'m':>9s} {'':>8s} {'/frame':>6s} {'m':>7s}")
    for r in rows:
        print(f"{r[0]:32s} {r[1]:7.0f} {r[2]:9.1f} {r[3]:9.1f} {r[4]:10.1f} {r[4] / base[4]:6.2f} {r[5]:7.1f} "
              f"{r[5] / base[5]:6.2f} {r[6]:8.2f} {r[7]:6.2f} {r[8]:9.2f} {r[9]:>8s} {r[10]:6.1f} {r[11]:7.2f}")
    per_epoch = max(int(round(sc.lidar.rate_hz / sc.gnss.rate_hz)), 1)
    print("\nmedians over frames (front end: the frames with a perception frame), one core; bounds (issue 17): "
          "front end <= 100 ms, match <= 150 ms; walls: detected per frame (mean); stated: the accepted "
          "matches' horizontal sigma (median)")
    print(f"the navigator runs the perception frame and the match once per GNSS epoch (1 in {per_epoch} frames): "
          "amortised per frame " + ", ".join(f"{r[0]} {r[2] + (r[3] + r[5]) / per_epoch:.1f} ms" for r in rows)
          + f" (10 Hz needs <= {1e3 / sc.lidar.rate_hz:.0f} ms)")


if __name__ == "__main__":
    main()
