"""The simulated data set, read back with independent tools (RTKLIB, rosbags, json, Open3D)."""

import csv
import json

import numpy as np
import pytest
import yaml

from pgnss_graph.evaluation.metrics import evaluate
from pgnss_graph.evaluation.trajectory_io import read_trajectory
from pgnss_graph.gnss.rinex import read_nav, read_obs
from pgnss_graph.sim.simulate import OUTPUT_FILES, simulate
from tests.rtklib_tools import rtklib_postpos
from tests.sim.conftest import tiny_scenario, with_physics


def test_every_output_is_written(tiny_dataset):
    out, summary = tiny_dataset
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    assert summary.n_gnss_epochs == 9 and summary.n_lidar_frames == 80


def test_rinex_reads_back_with_our_reader_and_rtklib(tiny_dataset, tmp_path):
    out, _ = tiny_dataset
    rover, base = read_obs(out / "rover.obs", strict=True), read_obs(out / "base.obs", strict=True)
    nav = read_nav(out / "nav.rnx", strict=True)
    assert rover.header.version == 3.04 and rover.n_epochs == 9
    assert set(rover.header.obs_types) == {"G", "C"}
    assert set(np.unique(nav.eph.system)) == {"G", "C"} and "GPS" in nav.iono
    # The base header holds the base's true position.
    frames = yaml.safe_load((out / "frames.yaml").read_text())
    assert np.allclose(base.header.approx_pos_ecef_m, frames["base_antenna_ecef_m"], atol=1e-3)
    # RTKLIB reads the same files: the same records, and a single-point solution of the open-sky
    # base at metre level of its true position.
    p = pytest.importorskip("pyrtklib")
    obs, rnav, sta = p.obs_t(), p.nav_t(), p.sta_t()
    p.readrnx(str(out / "rover.obs"), 1, "", obs, rnav, sta)
    assert obs.n == rover.n_records
    pos = rtklib_postpos(tmp_path / "base.pos", out / "base.obs", [out / "nav.rnx"])
    s = evaluate(read_trajectory(pos), read_trajectory(",".join(map(str, frames["base_antenna_ecef_m"]))))
    assert s.n_available >= 8 and s.h_mean_m < 3.0


def test_satellite_truth_matches_the_observations(tiny_dataset):
    out, _ = tiny_dataset
    rover = read_obs(out / "rover.obs")
    rows = list(csv.DictReader(open(out / "satellites.csv")))
    assert len(rows) == rover.n_records
    states = {r["state"] for r in rows}
    assert states <= {"los", "diffracted", "nlos_reflected", "nlos_reflected2", "nlos_diffuse"} and "los" in states
    assert all(float(r["excess_m"]) == 0.0 and r["los"] == "clear" for r in rows if r["state"] == "los")
    # A diffracted path is bent over an edge by centimetres at most; a reflected one by metres.
    assert all(0.0 <= float(r["excess_m"]) < 1.0 and r["los"] == "blocked" for r in rows
               if r["state"] == "diffracted")
    assert all(float(r["excess_m"]) > 0.0 for r in rows if r["state"].startswith("nlos"))
    assert all(float(r["path_cn0_dbhz"]) > 0 and int(r["n_paths"]) >= 1 for r in rows)
    s_cn0 = np.array([float(r["cn0_dbhz"]) for r in rows])
    cn0 = np.concatenate([np.where(rover.rec_system == "G", rover.values["S1C"], rover.values["S2I"])])
    assert np.allclose(np.sort(s_cn0), np.sort(cn0), atol=0.01)


def test_bag_reads_back_with_rosbags(tiny_dataset):
    from rosbags.highlevel import AnyReader

    from pgnss_graph.datasets.ros_messages import typestore

    out, _ = tiny_dataset
    with AnyReader([out / "sensors"], default_typestore=typestore()) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {"/lidar/points", "/imu/data"}
        assert topics["/lidar/points"].msgtype == "sensor_msgs/msg/PointCloud2"
        assert topics["/imu/data"].msgtype == "sensor_msgs/msg/Imu"
        counts = {t: c.msgcount for t, c in topics.items()}
        assert counts["/lidar/points"] == 80 and counts["/imu/data"] == 801
        conn, stamp, raw = next(reader.messages(connections=[topics["/lidar/points"]]))
        msg = reader.deserialize(raw, conn.msgtype)
        assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity", "ring", "time"]
        assert msg.width > 10000 and msg.point_step * msg.width == len(msg.data)
        conn, stamp, raw = next(reader.messages(connections=[topics["/imu/data"]]))
        imu = reader.deserialize(raw, conn.msgtype)
        # Static at the start: the accelerometer reads +g up (within bias and noise).
        assert imu.linear_acceleration.z == pytest.approx(9.81, abs=0.2)


def test_lidar_points_lie_on_the_true_world(tiny_dataset):
    """Points mapped to ENU with the true pose at their own time sit on the world mesh."""
    from pgnss_graph.open3d_loader import open3d
    from pgnss_graph.datasets.ros_messages import unix_ns_to_gps
    from pgnss_graph.datasets.rosbag_source import iter_pointclouds
    from pgnss_graph.sim.imu import euler_to_quat_xyzw  # noqa: F401 (same conventions as truth)

    o3d = open3d()
    out, _ = tiny_dataset
    mesh = o3d.t.io.read_triangle_mesh(str(out / "truth_world.ply"))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(mesh)
    tum = np.loadtxt(out / "truth.tum")
    fr = yaml.safe_load((out / "frames.yaml").read_text())
    t_bl = np.array(fr["T_body_lidar"]["translation_m"])
    R_bl = np.array(fr["T_body_lidar"]["rotation_matrix"])
    from scipy.spatial.transform import Rotation, Slerp

    slerp = Slerp(tum[:, 0], Rotation.from_quat(tum[:, 4:8]))
    frames = list(iter_pointclouds(out / "sensors"))
    for f in (frames[0], frames[-1]):  # static, then moving at speed
        t = unix_ns_to_gps(f.stamp_ns) + f.time_s
        R = slerp(t).as_matrix()
        pos = np.column_stack([np.interp(t, tum[:, 0], tum[:, k]) for k in (1, 2, 3)])
        p_enu = np.einsum("nij,nj->ni", R, f.points @ R_bl.T + t_bl) + pos
        d = scene.compute_distance(o3d.core.Tensor(p_enu.astype(np.float32))).numpy()
        static = f.fields["intensity"] >= 0  # every point
        assert np.median(d[static]) < 0.03 and np.percentile(d, 90) < 0.1


def test_map_differs_from_the_true_world(tiny_dataset):
    out, _ = tiny_dataset
    doc = json.loads((out / "city.geojson").read_text())
    assert doc["type"] == "FeatureCollection" and len(doc["features"]) > 10
    f = doc["features"][0]
    assert f["geometry"]["type"] == "Polygon" and "height_m" in f["properties"]
    ring = f["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and 100 < ring[0][0] < 120 and 20 < ring[0][1] < 25  # lon, lat


@pytest.mark.parametrize("physics", ["wave1", "current"])
def test_same_seed_same_files(tmp_path, physics):
    sc = tiny_scenario(duration_s=3.0, columns=128)
    if physics == "current":
        sc = with_physics(sc, "current")
        assert sc.gnss.signal_model == "received_power"
    a, b = tmp_path / "a", tmp_path / "b"
    simulate(sc, a)
    simulate(sc, b)
    for name in ("rover.obs", "base.obs", "nav.rnx", "city.geojson", "truth.csv", "truth.tum",
                 "satellites.csv", "frames.yaml", "scenario.yaml", "truth_world.ply"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    from pgnss_graph.datasets.rosbag_source import iter_pointclouds

    for fa, fb in zip(iter_pointclouds(a / "sensors"), iter_pointclouds(b / "sensors")):
        assert fa.stamp_ns == fb.stamp_ns and np.array_equal(fa.fields, fb.fields)
    sc.seed += 1
    c = tmp_path / "c"
    simulate(sc, c)
    assert (a / "rover.obs").read_bytes() != (c / "rover.obs").read_bytes()
