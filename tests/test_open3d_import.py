import numpy as np

from pgnss_graph.open3d_loader import open3d


def test_open3d_imports_and_ray_casts():
    o3d = open3d()
    box = o3d.geometry.TriangleMesh.create_box(2.0, 2.0, 2.0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(box))
    rays = o3d.core.Tensor(np.array([[1.0, 1.0, 10.0, 0.0, 0.0, -1.0]], np.float32))
    t_hit = scene.cast_rays(rays)["t_hit"].numpy()
    assert abs(t_hit[0] - 8.0) < 1e-5
