"""LiDAR frames from files: KITTI .bin, PCD (ASCII and binary), ROS2 bags, and the errors bad
files give (each names the file and the problem)."""

import numpy as np
import pytest

from pgnss_graph.open3d_loader import open3d
from pgnss_graph.datasets.lidar_files import iter_frames, iter_kitti_bins, iter_pcd
from pgnss_graph.datasets.pointcloud2 import from_columns
from pgnss_graph.datasets.ros_messages import BagWriter
from pgnss_graph.datasets.rosbag_source import iter_pointclouds
from pgnss_graph.errors import InputFileError, PgnssError

T0_NS = 1_700_000_000_123_456_789


def _records(n, seed):
    rng = np.random.default_rng(seed)
    rec = np.column_stack([rng.uniform(-50, 50, (n, 3)), rng.uniform(0, 1, n)]).astype("<f4")
    return rec


def _kitti_folder(path, n_scans=3, sizes=(100, 57, 230)):
    path.mkdir(parents=True, exist_ok=True)
    recs = []
    for i in range(n_scans):
        rec = _records(sizes[i], i)
        rec.tofile(path / f"{i:06d}.bin")
        recs.append(rec)
    return recs


def test_kitti_bins_read_back_points_and_intensity(tmp_path):
    recs = _kitti_folder(tmp_path / "velodyne")
    frames = list(iter_kitti_bins(tmp_path / "velodyne", rate_hz=10.0, t0_ns=T0_NS))
    assert len(frames) == 3
    for i, (fr, rec) in enumerate(zip(frames, recs)):
        assert fr.points.dtype == np.float64 and fr.points.shape == (len(rec), 3)
        assert np.array_equal(fr.points, rec[:, :3].astype(np.float64))
        assert np.array_equal(fr.fields["intensity"], rec[:, 3])
        assert np.array_equal(fr.fields["x"], rec[:, 0])
        assert fr.time_s is None  # KITTI scans carry no per-point time
        assert fr.stamp_ns == T0_NS + i * 100_000_000  # from the index and the rate


def test_kitti_times_files(tmp_path):
    seq = tmp_path / "00"
    _kitti_folder(seq / "velodyne")
    times = [0.0, 0.103736, 0.207338]
    # KITTI layout: sequences/00/times.txt next to sequences/00/velodyne/
    (seq / "times.txt").write_text("\n".join(f"{t:e}" for t in times) + "\n")
    st = [f.stamp_ns for f in iter_kitti_bins(seq / "velodyne")]
    assert st == [int(round(t * 1e9)) for t in times]
    # a times.txt inside the folder wins over the parent's
    (seq / "velodyne" / "times.txt").write_text("1.0\n1.5\n2.0\n3.0\n")
    assert [f.stamp_ns for f in iter_kitti_bins(seq / "velodyne")] == [1_000_000_000, 1_500_000_000, 2_000_000_000]
    # an explicit file
    other = tmp_path / "t.txt"
    other.write_text("5\n6\n7\n")
    assert [f.stamp_ns // 1_000_000_000 for f in iter_kitti_bins(seq / "velodyne", other)] == [5, 6, 7]


@pytest.mark.parametrize("content, match", [
    ("0.0\n0.1\n", "2 time stamps for 3 frames"),
    ("0.0\nzero point one\n0.2\n", "not a times file"),
    ("0.0\n0.2\n0.1\n", "line 3: stamp 0.1 does not come after 0.2"),
    ("0.0\nnan\n0.2\n", "line 2: stamp is not a number"),
])
def test_bad_kitti_times_files_are_named(tmp_path, content, match):
    _kitti_folder(tmp_path / "velodyne")
    bad = tmp_path / "velodyne" / "times.txt"
    bad.write_text(content)
    with pytest.raises(InputFileError, match=match) as e:
        list(iter_kitti_bins(tmp_path / "velodyne"))
    assert e.value.path == bad


def test_missing_explicit_times_file(tmp_path):
    _kitti_folder(tmp_path / "velodyne")
    with pytest.raises(InputFileError, match="times file not found") as e:
        list(iter_kitti_bins(tmp_path / "velodyne", tmp_path / "nope.txt"))
    assert e.value.path == tmp_path / "nope.txt"


def test_truncated_kitti_bin_names_the_file(tmp_path):
    _kitti_folder(tmp_path / "velodyne")
    f = tmp_path / "velodyne" / "000001.bin"
    f.write_bytes(f.read_bytes()[:-6])  # 57 records of 16 bytes, 6 bytes short
    frames = iter_kitti_bins(tmp_path / "velodyne")
    assert len(next(frames).points) == 100  # the scans before it are fine
    with pytest.raises(InputFileError, match="906 bytes is not a whole number of 16-byte") as e:
        next(frames)
    assert e.value.path == f and str(f) in str(e.value)
    assert isinstance(e.value, PgnssError)


def test_kitti_folder_errors(tmp_path):
    with pytest.raises(InputFileError, match="folder not found") as e:
        list(iter_kitti_bins(tmp_path / "absent"))
    assert e.value.path == tmp_path / "absent"
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputFileError, match="no KITTI .bin scans"):
        list(iter_kitti_bins(tmp_path / "empty"))
    (tmp_path / "file.bin").write_bytes(b"")
    with pytest.raises(InputFileError, match="not a folder"):
        list(iter_kitti_bins(tmp_path / "file.bin"))


def _pcd_header(n, data):
    return (f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity\n"
            f"SIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n")


def test_pcd_ascii_and_binary_written_by_hand(tmp_path):
    rec = _records(40, 7)
    asc = tmp_path / "a.pcd"
    asc.write_text(_pcd_header(len(rec), "ascii")
                   + "".join(" ".join(f"{v:.9g}" for v in r) + "\n" for r in rec))
    binf = tmp_path / "b.pcd"
    binf.write_bytes(_pcd_header(len(rec), "binary").encode() + rec.astype("<f4").tobytes())
    for f in (asc, binf):
        (fr,) = list(iter_pcd(f, t0_ns=T0_NS))
        assert np.allclose(fr.points, rec[:, :3].astype(float), rtol=0, atol=1e-5)
        assert fr.stamp_ns == T0_NS and fr.time_s is None


def test_pcd_folder_written_by_open3d(tmp_path):
    o3d = open3d()
    pts = [_records(n, n)[:, :3].astype(float) for n in (30, 45)]
    for name, p, ascii_ in (("1.pcd", pts[1], True), ("0.pcd", pts[0], False)):
        assert o3d.io.write_point_cloud(str(tmp_path / name), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)),
                                        write_ascii=ascii_)
    frames = list(iter_pcd(tmp_path, rate_hz=5.0))
    assert [len(f.points) for f in frames] == [30, 45]  # name order
    for f, p in zip(frames, pts):
        assert np.allclose(f.points, p, atol=1e-5)
    assert [f.stamp_ns for f in frames] == [0, 200_000_000]


def test_bad_pcd_files_are_named(tmp_path):
    junk = tmp_path / "junk.pcd"
    junk.write_text("this is not a point cloud\n")
    with pytest.raises(InputFileError, match="no points could be read") as e:
        list(iter_pcd(junk))
    assert e.value.path == junk
    with pytest.raises(InputFileError, match="PCD file not found"):
        list(iter_pcd(tmp_path / "absent.pcd"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputFileError, match="no .pcd files"):
        list(iter_pcd(tmp_path / "empty"))


def _bag(path, n=3, columns=None, lidar_topic="/lidar/points"):
    bw = BagWriter(path, lidar_topic=lidar_topic)
    written = []
    for k in range(n):
        m = 50 + 10 * k
        rng = np.random.default_rng(k)
        cols = columns or {"x": rng.normal(0, 10, m).astype("<f4"), "y": rng.normal(0, 10, m).astype("<f4"),
                           "z": rng.normal(0, 1, m).astype("<f4"), "intensity": rng.uniform(0, 255, m).astype("<f4"),
                           "ring": rng.integers(0, 32, m).astype("<u2"),
                           "time": np.linspace(0, 0.1, m).astype("<f4")}
        stamp = T0_NS + k * 100_000_000
        bw.write_points(stamp, "lidar", cols)
        written.append((stamp, cols))
    bw.close()
    return written


def test_ros2_bag_frames_read_back(tmp_path):
    written = _bag(tmp_path / "bag")
    frames = list(iter_pointclouds(tmp_path / "bag"))
    assert len(frames) == 3
    for fr, (stamp, cols) in zip(frames, written):
        assert fr.stamp_ns == stamp
        assert np.array_equal(fr.points, np.column_stack([cols["x"], cols["y"], cols["z"]]).astype(float))
        assert np.allclose(fr.time_s, cols["time"].astype(float))
        assert np.array_equal(fr.fields["ring"], cols["ring"])


def test_bag_without_the_topic_names_the_bag_and_its_topics(tmp_path):
    _bag(tmp_path / "bag", n=1, lidar_topic="/velodyne_points")
    with pytest.raises(InputFileError) as e:
        list(iter_pointclouds(tmp_path / "bag", "/lidar/points"))
    msg = str(e.value)
    assert e.value.path == tmp_path / "bag" and str(tmp_path / "bag") in msg
    assert "'/lidar/points'" in msg and "/velodyne_points" in msg and "/imu/data" in msg


def test_pointcloud2_without_xyz_is_named(tmp_path):
    cols = {"range": np.ones(20, "<f4"), "intensity": np.ones(20, "<f4")}
    _bag(tmp_path / "bag", n=1, columns=cols)
    with pytest.raises(InputFileError, match="no x/y/z fields") as e:
        list(iter_pointclouds(tmp_path / "bag"))
    assert e.value.path == tmp_path / "bag" and "intensity, range" in str(e.value)


def _write_raw_cloud(path, width, fields=None):
    """A PointCloud2 whose header claims ``width`` points (the data holds 10)."""
    bw = BagWriter(path)
    data, f, step = from_columns({"x": np.ones(10, "<f4"), "y": np.ones(10, "<f4"), "z": np.ones(10, "<f4")})
    f = fields or f
    msg = bw._pc2(header=bw._header(T0_NS, "lidar"), height=1, width=width,
                  fields=[bw._pf(name=nm, offset=off, datatype=dt, count=c) for nm, off, dt, c in f],
                  is_bigendian=False, point_step=step, row_step=step * width, data=data, is_dense=True)
    bw.writer.write(bw.c_lidar, T0_NS, bw.ts.serialize_cdr(msg, bw._pc2.__msgtype__))
    bw.close()


def test_pointcloud2_with_short_data_is_named(tmp_path):
    _write_raw_cloud(tmp_path / "bag", width=25)
    with pytest.raises(InputFileError, match="message 0 on /lidar/points: PointCloud2 data holds 120 bytes") as e:
        list(iter_pointclouds(tmp_path / "bag"))
    assert e.value.path == tmp_path / "bag"


def test_pointcloud2_with_an_unknown_datatype_is_named(tmp_path):
    _write_raw_cloud(tmp_path / "bag", width=10, fields=[("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 42, 1)])
    with pytest.raises(InputFileError, match="unknown datatype 42") as e:
        list(iter_pointclouds(tmp_path / "bag"))
    assert e.value.path == tmp_path / "bag"


def test_not_a_bag(tmp_path):
    f = tmp_path / "x.bag"
    f.write_bytes(b"\x00" * 100)
    with pytest.raises(InputFileError, match="cannot open as a ROS1/ROS2 bag") as e:
        list(iter_pointclouds(f))
    assert e.value.path == f


def test_iter_frames_dispatches_on_the_source(tmp_path):
    recs = _kitti_folder(tmp_path / "kitti")
    k = list(iter_frames(tmp_path / "kitti"))
    assert [len(f.points) for f in k] == [len(r) for r in recs] and "intensity" in k[0].fields.dtype.names
    (tmp_path / "pcds").mkdir()
    p = _records(25, 3)[:, :3].astype(float)
    o3d = open3d()
    o3d.io.write_point_cloud(str(tmp_path / "pcds" / "0.pcd"), o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)))
    for src in (tmp_path / "pcds", tmp_path / "pcds" / "0.pcd"):
        (fr,) = list(iter_frames(src))
        assert np.allclose(fr.points, p, atol=1e-5) and fr.fields.dtype.names == ("x", "y", "z")
    _bag(tmp_path / "bag", n=2)
    b = list(iter_frames(tmp_path / "bag"))
    assert len(b) == 2 and b[0].time_s is not None and "ring" in b[0].fields.dtype.names
    with pytest.raises(InputFileError, match="LiDAR source not found"):
        iter_frames(tmp_path / "absent")
    (tmp_path / "nothing").mkdir()
    with pytest.raises(InputFileError, match="no KITTI .bin or .pcd files and is not a ROS2 bag") as e:
        iter_frames(tmp_path / "nothing")
    assert e.value.path == tmp_path / "nothing"


def test_truncated_pcd_is_named_not_padded_with_zeros(tmp_path):
    """Open3D reads a truncated ASCII PCD as the header's point count, the missing ones (0, 0, 0)."""
    from tests.conftest import data_path

    src = data_path("urbannav-hk-lidar-frame", "2.pcd")
    lines = src.read_text().splitlines(keepends=True)
    cut = tmp_path / "cut.pcd"
    cut.write_text("".join(lines[: len(lines) // 2]) + lines[len(lines) // 2][:7])  # mid-line too
    with pytest.raises(InputFileError, match=r"truncated: the header says 64672 points, the data hold \d+") as e:
        list(iter_pcd(cut))
    assert e.value.path == cut
    rec = _records(40, 3)
    binf = tmp_path / "b.pcd"
    binf.write_bytes(_pcd_header(len(rec), "binary").encode() + rec.astype("<f4").tobytes()[:-10])
    with pytest.raises(InputFileError, match="says 40 points of 16 bytes, the data hold 39"):
        list(iter_pcd(binf))
    (fr,) = list(iter_pcd(src))  # the whole file still reads
    assert len(fr.points) == 64672


def test_frame_span_says_whether_stamps_are_absolute(tmp_path):
    from pgnss_graph.datasets.lidar_files import frame_span

    _kitti_folder(tmp_path / "velodyne")
    assert frame_span(tmp_path / "velodyne", rate_hz=5.0) == (0, 400_000_000, False)
    assert frame_span(tmp_path / "velodyne", t0_ns=T0_NS) == (T0_NS, T0_NS + 200_000_000, True)
    (tmp_path / "abs.txt").write_text("1621218660.0\n1621218660.1\n1621218660.2\n")
    first, last, absolute = frame_span(tmp_path / "velodyne", times_file=tmp_path / "abs.txt")
    assert absolute and first == 1621218660_000_000_000 and last - first == pytest.approx(2e8, abs=1e3)
    frames = list(iter_frames(tmp_path / "velodyne", times_file=tmp_path / "abs.txt"))
    assert [f.stamp_ns for f in frames][0] == first
