"""Perception: top edges against ray casting, wall detection on constructed and real scans,
NLOS decisions and corrections against explicit geometry, bad frames."""

import numpy as np
import pytest

from pgnss_graph.citymodel.footprints import Footprint
from pgnss_graph.citymodel.mesh import RayScene, TriangleMesh, Walls, boxes, extrude, ground_plane
from pgnss_graph.perception.frontend import PerceptionFrontEnd, detect_walls
from pgnss_graph.perception.height import HeightSource
from pgnss_graph.perception.nlos import CORRECTED, EXCLUDED, LOS, NlosConfig, decide
from pgnss_graph.perception.segmentation import SegmentationConfig
from pgnss_graph.perception.skyplot import nlos_flags, top_edges
from pgnss_graph.perception.surfaces import SurfaceConfig
from pgnss_graph.sim.lidar import LidarModel
from pgnss_graph.sim.scenario import Lidar
from pgnss_graph.sim.trajectory import MotionSample
from tests.conftest import data_path

NORTH = Footprint(np.array([[0.0, 10.0], [60.0, 10.0], [60.0, 40.0], [0.0, 40.0]]), 0.0, 50.0)
SOUTH = Footprint(np.array([[0.0, -40.0], [60.0, -40.0], [60.0, -12.0], [0.0, -12.0]]), 0.0, 30.0)


def _wall(walls: Walls, y: float) -> Walls:
    k = np.nonzero((np.abs(walls.p0[:, 1] - y) < 1e-9) & (np.abs(walls.p1[:, 1] - y) < 1e-9))[0]
    return Walls(walls.p0[k], walls.p1[k], walls.z0[k], walls.z1[k], walls.normal[k], walls.owner[k])


def _sky(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    az, el = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.03, 1.5, n)
    return az, el, np.column_stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])


def test_top_edges_agree_with_ray_casting():
    mesh, walls = extrude([NORTH, SOUTH])
    w = Walls(*[np.concatenate([getattr(_wall(walls, 10.0), f), getattr(_wall(walls, -12.0), f)])
                for f in ("p0", "p1", "z0", "z1", "normal", "owner")])
    a = np.array([30.0, 0.0, 2.0])
    az, el, s = _sky()
    blocked = RayScene(mesh).blocked(np.repeat(a[None], len(az), 0), s)
    flags = nlos_flags(top_edges(w, a), az, el)
    assert blocked.sum() > 500 and np.mean(blocked == flags) == 1.0


def test_corrections_follow_the_mirror_image_geometry():
    mesh, walls = extrude([NORTH, SOUTH])
    w = Walls(*[np.concatenate([getattr(_wall(walls, 10.0), f), getattr(_wall(walls, -12.0), f)])
                for f in ("p0", "p1", "z0", "z1", "normal", "owner")])
    a = np.array([30.0, 0.0, 2.0])
    az, el, s = _sky(800, 1)
    dec = decide(w, a, s, az, el, NlosConfig())
    nl = dec.nlos
    assert np.all(dec.action[~nl] == LOS)
    corr = dec.action == CORRECTED
    assert corr.sum() > 50 and np.any(dec.action == EXCLUDED)
    # Satellites behind the north building (north half) reflect off the south wall at y = -12:
    # excess = 2 alpha s.n with alpha = 12 m and n = +y.
    north = corr & (s[:, 1] > 0)
    assert np.allclose(dec.excess_m[north], 2 * 12.0 * s[north, 1], atol=1e-9)
    assert np.all(np.isinf(dec.extra_var_m2[dec.action == EXCLUDED]))


def _scan(world: TriangleMesh, boxes_lo_hi=None, n_beams: int | None = None, with_ring: bool = False,
          fov_deg: tuple[float, float] | None = None):
    kw = {} if fov_deg is None else {"vertical_fov_deg": fov_deg}
    cfg = Lidar(columns=1024, **kw) if n_beams is None else Lidar(columns=1024, n_beams=n_beams, **kw)
    lid = LidarModel(cfg, np.eye(3), np.array([0.0, 0.0, 1.85]))

    class Static:
        def sample(self, t):
            t = np.atleast_1d(t)
            z = np.zeros(t.size)
            return MotionSample(t, np.column_stack([np.full(t.size, 30.0), z, z + 0.0]), z, np.zeros((t.size, 3)),
                                np.zeros((t.size, 3)), z, z, z, z, np.zeros((t.size, 3)))

    fr = lid.scan(0.0, Static(), RayScene(world), None, np.random.default_rng(0))
    pts = np.column_stack([fr.x, fr.y, fr.z]).astype(float)
    return (pts, np.asarray(fr.ring)) if with_ring else pts


def test_walls_are_detected_and_a_bus_is_not():
    bmesh, _ = extrude([NORTH, SOUTH])
    bus = boxes(np.array([[30.0, -5.0, 2.2]]), np.array([[11.0, 2.5, 4.4]]), np.zeros(1), 6)
    world = TriangleMesh.merge([ground_plane(-300, 300, -300, 300), bmesh, bus])
    pts = _scan(world)
    fw = detect_walls(pts, SegmentationConfig(), SurfaceConfig())
    assert not fw.reason
    ys = [0.5 * (w.p0[1] + w.p1[1]) for w in fw.walls if abs(w.normal[1]) > 0.99]
    # The sensor is at (30, 0): walls at y = +10 and y = -12 in the sensor frame.
    assert any(abs(y - 10.0) < 0.3 for y in ys) and any(abs(y + 12.0) < 0.3 for y in ys)
    assert not any(abs(y + 5.0 + 1.25) < 0.5 or abs(y + 5.0 - 1.25) < 0.5 for y in ys)  # bus faces
    for w in fw.walls:
        if abs(0.5 * (w.p0[1] + w.p1[1]) - 10.0) < 0.3:
            assert w.normal[1] < -0.99 and w.length_m > 20.0  # faces the sensor


def test_a_dense_sensor_finds_the_same_walls_on_every_second_line():
    """A 64-beam frame's walls are detected on its even lines (SegmentationConfig.max_lines 32):
    half the points, the same street walls as from every line."""
    bmesh, _ = extrude([NORTH, SOUTH])
    pts, ring = _scan(TriangleMesh.merge([ground_plane(-300, 300, -300, 300), bmesh]), n_beams=64, with_ring=True)
    full = detect_walls(pts, SegmentationConfig(max_lines=None), SurfaceConfig(), ring)
    thin = detect_walls(pts, SegmentationConfig(), SurfaceConfig(), ring)
    assert detect_walls(pts, SegmentationConfig(), SurfaceConfig()).n_points == full.n_points  # no ring: all
    assert 0.4 * full.n_points < thin.n_points < 0.6 * full.n_points

    def street(fw):
        return sorted((0.5 * (w.p0[1] + w.p1[1]), w.length_m, w.normal[1]) for w in fw.walls
                      if abs(w.normal[1]) > 0.99 and w.length_m > 20.0)

    a, b = street(full), street(thin)
    assert [round(y) for y, _, _ in a] == [-12, 10] and len(b) == len(a)
    for (ya, la, na), (yb, lb, nb) in zip(a, b):
        assert abs(ya - yb) < 0.1 and abs(la - lb) < 0.1 * la and np.sign(na) == np.sign(nb)


@pytest.mark.parametrize("points, reason", [
    (np.zeros((0, 3)), "valid points"),
    (np.full((5000, 3), np.nan), "valid points"),
])
def test_bad_frames_give_reasons_not_exceptions(points, reason):
    fw = detect_walls(points, SegmentationConfig(), SurfaceConfig())
    assert fw.walls == [] and reason in fw.reason
    fe = PerceptionFrontEnd(HeightSource(), np.eye(3), np.zeros(3))
    fe.update(points, 1.0, np.eye(3), np.zeros(3))
    az, el, s = _sky(10)
    dec = fe.decide(1.0, np.zeros(3), s, az, el)
    assert np.all(dec.action == LOS) and fe.skipped


def test_no_ground_frame_still_clusters():
    rng = np.random.default_rng(0)
    wall = np.column_stack([rng.uniform(-10, 10, 4000), np.full(4000, 8.0) + rng.normal(0, 0.02, 4000),
                            rng.uniform(0.0, 6.0, 4000)])
    fw = detect_walls(wall, SegmentationConfig(), SurfaceConfig())
    assert "no ground plane" in fw.reason and len(fw.walls) >= 1


def test_height_extension_from_the_city_model():
    fp = Footprint(np.array([[0.0, 10.0], [60.0, 10.0], [60.0, 40.0], [0.0, 40.0]]), 0.0, 87.0, "tall")
    hs = HeightSource([fp], default_height_m=40.0)
    from pgnss_graph.perception.surfaces import Wall

    w = Wall(np.array([5.0, 10.8]), np.array([40.0, 10.6]), -0.2, 4.5, np.array([0.0, -1.0, 0.0]), 100)
    hs.extend(w, np.array([30.0, 0.0, 1.85]), 10.0)
    assert w.height_m == 87.0 and w.height_source == "city model"
    far = Wall(np.array([5.0, 30.0]), np.array([40.0, 30.0]), -0.2, 4.5, np.array([0.0, -1.0, 0.0]), 100)
    hs.extend(far, np.array([30.0, 0.0, 1.85]), 10.0)
    assert far.height_source == "observed" and far.height_m == 4.5  # roof edge seen below the FOV top


@pytest.mark.parametrize("fov_deg, low_seen", [((-30.0, 10.0), False), ((-15.0, 15.0), True)])
def test_a_roof_edge_seen_is_told_from_a_top_cut_off_by_the_field_of_view(fov_deg, low_seen):
    """The sensor at (30, 0, 1.85): a 50 m facade at y = +10 (its top above every beam) and a
    4.4 m wall at y = -12, its top 12 deg up: above a +10 deg sensor's top beam (cut off, its
    height unknown), below a +15 deg sensor's (the beams pass over it: roof edge seen). The
    field of view is read off the frame's own returns; the old fixed 10 deg limit (minus 2)
    took the +15 deg sensor's low wall for a cut-off building and raised it to the default."""
    from pgnss_graph.perception.frontend import top_beam_elevation
    from pgnss_graph.perception.surfaces import transform_walls

    low = Footprint(np.array([[0.0, -40.0], [60.0, -40.0], [60.0, -12.0], [0.0, -12.0]]), 0.0, 4.4)
    bmesh, _ = extrude([NORTH, low])
    pts = _scan(TriangleMesh.merge([ground_plane(-300, 300, -300, 300), bmesh]), n_beams=16, fov_deg=fov_deg)
    assert np.degrees(top_beam_elevation(pts)) == pytest.approx(fov_deg[1], abs=0.1)
    fw = detect_walls(pts, SegmentationConfig(), SurfaceConfig())
    assert np.degrees(fw.top_beam_el_rad) == pytest.approx(fov_deg[1], abs=0.1)

    def at(y):
        return [w for w in fw.walls if abs(w.normal[1]) > 0.99 and abs(0.5 * (w.p0[1] + w.p1[1]) - y) < 0.3]

    tall, short = at(10.0), at(-12.0)
    assert tall and short
    assert not any(w.roof_seen for w in tall) and all(w.roof_seen == low_seen for w in short)
    # with no city model: a cut-off wall takes the default height, a seen one its observed top
    hs = HeightSource(default_height_m=40.0)
    sensor = np.array([30.0, 0.0, 1.85])
    tall, short = transform_walls(tall, np.eye(3), sensor), transform_walls(short, np.eye(3), sensor)
    for w in tall + short:
        hs.extend(w, sensor, 10.0)
    assert all(w.height_source == "default" and w.height_m == 40.0 for w in tall)
    for w in short:
        if low_seen:
            assert w.height_source == "observed" and 3.8 < w.height_m <= 4.4  # a beam below the roof
        else:
            assert w.height_source == "default" and w.height_m == 40.0


def test_top_beam_ignores_a_few_spurious_returns():
    from pgnss_graph.perception.frontend import top_beam_elevation

    rng = np.random.default_rng(1)
    el = np.deg2rad(rng.choice(np.arange(-15.0, 15.1, 2.0), 20000))
    az = rng.uniform(0, 2 * np.pi, el.size)
    r = rng.uniform(5, 50, el.size)
    pts = np.column_stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)])
    pts[:5, 2] = 30.0  # five returns far above the top beam (a bird, rain)
    assert np.degrees(top_beam_elevation(pts)) == pytest.approx(15.0, abs=1e-6)


def test_an_unmapped_cut_off_wall_keeps_its_observed_top_where_the_map_covers_the_place():
    """A wall no footprint edge explains (a tree crown, a vehicle) with its top cut off: the
    observed top where the city model covers the place, the default height where it does not
    (or with ``unmapped_observed`` off); a mapped wall takes the map's height either way."""
    from pgnss_graph.perception.surfaces import Wall

    fp = Footprint(np.array([[0.0, 10.0], [60.0, 10.0], [60.0, 40.0], [0.0, 40.0]]), 0.0, 87.0, "tall")
    nrm = np.array([0.0, -1.0, 0.0])

    def wall(y, x0=5.0, x1=12.0):
        return Wall(np.array([x0, y]), np.array([x1, y]), 0.5, 6.5, nrm, 60, roof_seen=False)

    sensor = np.array([8.0, 0.0, 1.85])
    for on, source, h in ((True, "unmapped", 6.5), (False, "default", 40.0)):
        hs = HeightSource([fp], default_height_m=40.0, unmapped_observed=on)
        crown = wall(-3.0)  # 13 m in front of the mapped facade, 2 m beside the car
        hs.extend(crown, sensor, 10.0)
        assert (crown.height_source, crown.height_m) == (source, h)
        facade = wall(10.4)
        hs.extend(facade, sensor, 10.0)
        assert (facade.height_source, facade.height_m) == ("city model", 87.0)
        far = wall(-3.0, 300.0, 307.0)  # no footprint within 50 m: the map says nothing there
        hs.extend(far, sensor, 10.0)
        assert (far.height_source, far.height_m) == ("default", 40.0)


def test_a_frame_that_sees_the_roof_edge_replaces_the_default_height():
    from pgnss_graph.perception.surfaces import Wall, WallMap

    nrm = np.array([0.0, -1.0, 0.0])
    m = WallMap(SurfaceConfig())
    first = Wall(np.array([0.0, 10.0]), np.array([8.0, 10.0]), 0.0, 5.0, nrm, 50, height_m=40.0,
                 height_source="default", roof_seen=False)
    m.add([first], 1.0)
    later = Wall(np.array([4.0, 10.1]), np.array([14.0, 10.1]), 0.0, 7.2, nrm, 50, height_m=7.2,
                 height_source="observed", roof_seen=True)
    m.add([later], 2.0)
    assert len(m.walls) == 1
    w = m.walls[0]
    assert (w.height_source, w.height_m, w.hits) == ("observed", 7.2, 2)
    # a closer frame, its top cut off again, does not undo it
    m.add([Wall(np.array([2.0, 10.0]), np.array([9.0, 10.0]), 0.0, 4.0, nrm, 50, height_m=40.0,
                height_source="default", roof_seen=False)], 3.0)
    assert (m.walls[0].height_source, m.walls[0].height_m) == ("observed", 7.2)


@pytest.mark.realdata
def test_real_hong_kong_scan_walls_and_skyplot(tmp_path):
    from pgnss_graph.open3d_loader import open3d
    from pgnss_graph.evaluation.plots import skyplot
    from pgnss_graph.perception.skyplot import SkyView
    from pgnss_graph.perception.surfaces import as_walls

    pcd = data_path("urbannav-hk-lidar-frame", "2.pcd")
    pts = open3d().t.io.read_point_cloud(str(pcd)).point.positions.numpy()
    fw = detect_walls(pts, SegmentationConfig(), SurfaceConfig())
    street = [w for w in fw.walls if abs(w.normal[0]) > 0.95 and w.length_m > 15.0]
    sides = {np.sign(0.5 * (w.p0[0] + w.p1[0])) for w in street}
    assert sides == {-1.0, 1.0}  # the street's walls on both sides (x = -2.5 m and x = +7 m)
    walls = as_walls(fw.walls, 40.0)
    edges = top_edges(walls, np.array([0.0, 0.0, 0.3]))
    az = np.deg2rad(np.array([0.0, 90.0, 180.0, 270.0]))
    el = edges.elevation_at(az)
    assert np.degrees(el[1]) > 60 and np.degrees(el[3]) > 60  # east and west: walls close by
    view = SkyView(edges, np.array(["G01"]), np.array([0.0]), np.array([1.2]), np.array([LOS]))
    out = skyplot(view, tmp_path / "scan.png", "UrbanNav HK scan")
    assert out.stat().st_size > 20_000


def test_clusters_are_open3ds_dbscan_groups_with_their_boxes():
    """Each cluster holds exactly the points Open3D's DBSCAN labels alike (in the cloud's order),
    and its upright box is the rectangle the points were drawn in."""
    from pgnss_graph.open3d_loader import open3d
    from pgnss_graph.perception.segmentation import cluster_points

    rng = np.random.default_rng(2)
    yaw = np.radians(30.0)
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    car = np.c_[rng.uniform(-2.0, 2.0, (600, 1)), rng.uniform(-0.8, 0.8, (600, 1))] @ R.T + [10.0, 5.0]
    car = np.c_[car, rng.uniform(-1.0, 0.5, 600)]
    wall = np.c_[rng.uniform(-15.0, 15.0, 3000), np.full(3000, -9.0), rng.uniform(-1.5, 8.0, 3000)]
    stray = rng.uniform(-40.0, 40.0, (5, 3))
    pts = np.vstack([wall, car, stray])
    cfg = SegmentationConfig()
    got = cluster_points(pts, cfg)
    pc = open3d().geometry.PointCloud(open3d().utility.Vector3dVector(pts)).voxel_down_sample(cfg.voxel_m)
    p = np.asarray(pc.points)
    lab = np.asarray(pc.cluster_dbscan(cfg.cluster_eps_m, cfg.cluster_min_points))
    want = [p[lab == k] for k in range(lab.max() + 1) if (lab == k).sum() >= cfg.cluster_min_points]
    assert len(got) == len(want) == 2
    for c, q in zip(got, want):
        assert np.array_equal(c.points, q)
    box = next(c.box for c in got if c.length_m < 6.0)
    assert box[6] == pytest.approx(4.0, abs=0.3) and box[7] == pytest.approx(1.6, abs=0.3)
    assert np.degrees(box[5]) % 180.0 == pytest.approx(30.0, abs=2.0)
    assert box[:2] == pytest.approx([10.0, 5.0], abs=0.2)
