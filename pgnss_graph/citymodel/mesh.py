"""Triangle meshes of city models and ray casting against them (Open3D ``RaycastingScene``).

Meshes are plain numpy arrays (vertices (n, 3) float, triangles (m, 3) int) so that they can be
built, merged and saved without Open3D; :class:`RayScene` wraps Open3D's BVH ray caster.
Walls (vertical faces of extruded footprints) are kept as rectangles for reflection geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from ..open3d_loader import open3d
from .footprints import Footprint


@dataclass
class TriangleMesh:
    """Vertices (n, 3) metres and triangles (m, 3) vertex indices; ``label`` (m,) per triangle."""

    vertices: np.ndarray
    triangles: np.ndarray
    labels: np.ndarray

    @classmethod
    def empty(cls) -> "TriangleMesh":
        return cls(np.zeros((0, 3)), np.zeros((0, 3), np.int32), np.zeros(0, np.int32))

    @classmethod
    def merge(cls, meshes: list["TriangleMesh"]) -> "TriangleMesh":
        verts, tris, labels, off = [], [], [], 0
        for m in meshes:
            verts.append(m.vertices)
            tris.append(m.triangles + off)
            labels.append(m.labels)
            off += len(m.vertices)
        if not verts:
            return cls.empty()
        return cls(np.vstack(verts), np.vstack(tris).astype(np.int32), np.concatenate(labels))

    @property
    def n_triangles(self) -> int:
        return int(len(self.triangles))

    def write_ply(self, path) -> None:
        """ASCII-free binary PLY with per-face labels (readable by Open3D, MeshLab, trimesh)."""
        v = self.vertices.astype("<f4")
        header = (f"ply\nformat binary_little_endian 1.0\ncomment pgnss_graph city mesh\n"
                  f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
                  f"element face {len(self.triangles)}\nproperty list uchar int vertex_indices\n"
                  f"property int label\nend_header\n").encode()
        faces = np.zeros(len(self.triangles), dtype=[("n", "u1"), ("idx", "<i4", (3,)), ("label", "<i4")])
        faces["n"] = 3
        faces["idx"] = self.triangles
        faces["label"] = self.labels
        with open(path, "wb") as f:
            f.write(header)
            f.write(v.tobytes())
            f.write(faces.tobytes())


@dataclass
class Walls:
    """Vertical wall rectangles.

    Attributes
    ----------
    p0, p1 : (n, 2) wall base end points (ENU metres), outward normal on the right of p0 -> p1
    z0, z1 : (n,) bottom and top heights
    normal : (n, 3) unit outward normals (horizontal)
    owner : (n,) index of the footprint the wall belongs to
    """

    p0: np.ndarray
    p1: np.ndarray
    z0: np.ndarray
    z1: np.ndarray
    normal: np.ndarray
    owner: np.ndarray

    def __len__(self) -> int:
        return int(self.z0.size)

    @property
    def length_m(self) -> np.ndarray:
        return np.linalg.norm(self.p1 - self.p0, axis=1)

    @property
    def direction(self) -> np.ndarray:
        """(n, 3) unit vectors along the wall base, p0 -> p1."""
        d = self.p1 - self.p0
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        return np.column_stack([d, np.zeros(len(d))])


def extrude(footprints: list[Footprint], label: int = 1) -> tuple[TriangleMesh, Walls]:
    """Prism meshes of footprints (sides, roof and floor) and their wall rectangles."""
    verts, tris, p0s, p1s, z0s, z1s, owners = [], [], [], [], [], [], []
    off = 0
    for k, fp in enumerate(footprints):
        xy = fp.xy_m
        n = len(xy)
        bottom = np.column_stack([xy, np.full(n, fp.base_m)])
        top = np.column_stack([xy, np.full(n, fp.top_m)])
        verts += [bottom, top]
        i = np.arange(n)
        j = (i + 1) % n
        # Side quads (counter-clockwise footprint -> outward-facing triangles).
        tris.append(np.column_stack([off + i, off + j, off + n + j]))
        tris.append(np.column_stack([off + i, off + n + j, off + n + i]))
        cap = _triangulate(xy)
        tris.append(off + n + cap)            # roof
        tris.append(off + cap[:, ::-1])       # floor
        off += 2 * n
        p0s.append(xy)
        p1s.append(xy[j])
        z0s.append(np.full(n, fp.base_m))
        z1s.append(np.full(n, fp.top_m))
        owners.append(np.full(n, k))
    if not verts:
        return TriangleMesh.empty(), Walls(*(np.zeros((0, 2)),) * 2, np.zeros(0), np.zeros(0),
                                           np.zeros((0, 3)), np.zeros(0, int))
    t = np.vstack(tris).astype(np.int32)
    mesh = TriangleMesh(np.vstack(verts), t, np.full(len(t), label, np.int32))
    p0, p1 = np.vstack(p0s), np.vstack(p1s)
    d = p1 - p0
    nrm = np.column_stack([d[:, 1], -d[:, 0], np.zeros(len(d))])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    walls = Walls(p0, p1, np.concatenate(z0s), np.concatenate(z1s), nrm, np.concatenate(owners))
    keep = walls.length_m > 1e-6
    return mesh, Walls(p0[keep], p1[keep], walls.z0[keep], walls.z1[keep], nrm[keep], walls.owner[keep])


def _triangulate(xy: np.ndarray) -> np.ndarray:
    """(k, 3) indices into xy of a triangulation of the polygon (convex: fan; else constrained)."""
    n = len(xy)
    if n == 3:
        return np.array([[0, 1, 2]])
    if _is_convex(xy):
        return np.column_stack([np.zeros(n - 2, int), np.arange(1, n - 1), np.arange(2, n)])
    poly = shapely.Polygon(xy)
    if not poly.is_valid:
        poly = shapely.make_valid(poly)
    tri = shapely.constrained_delaunay_triangles(poly)
    out = []
    for g in getattr(tri, "geoms", [tri]):
        c = np.asarray(g.exterior.coords)[:3]
        idx = [int(np.argmin(np.sum((xy - v) ** 2, axis=1))) for v in c]
        a, b, cc = xy[idx[0]], xy[idx[1]], xy[idx[2]]
        if (b[0] - a[0]) * (cc[1] - a[1]) - (b[1] - a[1]) * (cc[0] - a[0]) < 0:
            idx = idx[::-1]
        out.append(idx)
    return np.array(out, dtype=int).reshape(-1, 3)


def _is_convex(xy: np.ndarray) -> bool:
    d1 = np.roll(xy, -1, axis=0) - xy
    d2 = np.roll(xy, -2, axis=0) - np.roll(xy, -1, axis=0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return bool(np.all(cross >= -1e-9))


def boxes(centres: np.ndarray, sizes: np.ndarray, yaws: np.ndarray, label: int) -> TriangleMesh:
    """Oriented boxes (centre (n, 3), size (n, 3) = length, width, height, yaw (n,)) as triangles."""
    centres, sizes, yaws = np.atleast_2d(centres), np.atleast_2d(sizes), np.atleast_1d(yaws)
    n = len(centres)
    if n == 0:
        return TriangleMesh.empty()
    unit = np.array([[x, y, z] for z in (-0.5, 0.5) for y in (-0.5, 0.5) for x in (-0.5, 0.5)])
    faces = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                      [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    c, s = np.cos(yaws), np.sin(yaws)
    rot = np.zeros((n, 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1], rot[:, 2, 2] = c, -s, s, c, 1.0
    local = unit[None, :, :] * sizes[:, None, :]
    v = np.einsum("nij,nkj->nki", rot, local) + centres[:, None, :]
    t = (faces[None, :, :] + 8 * np.arange(n)[:, None, None]).reshape(-1, 3)
    return TriangleMesh(v.reshape(-1, 3), t.astype(np.int32), np.full(len(t), label, np.int32))


def ground_plane(xmin: float, xmax: float, ymin: float, ymax: float, z: float = 0.0,
                 label: int = 0) -> TriangleMesh:
    v = np.array([[xmin, ymin, z], [xmax, ymin, z], [xmax, ymax, z], [xmin, ymax, z]])
    return TriangleMesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32), np.full(2, label, np.int32))


def height_field(xmin: float, xmax: float, ymin: float, ymax: float, spacing_m: float,
                 heights: np.ndarray, label: int = 0) -> TriangleMesh:
    """A terrain mesh from a (ny, nx) grid of heights (row j at y = ymin + j * spacing)."""
    ny, nx = heights.shape
    xs = xmin + spacing_m * np.arange(nx)
    ys = ymin + spacing_m * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys)
    v = np.column_stack([gx.ravel(), gy.ravel(), heights.ravel()])
    i = np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]
    i = i.ravel()
    t = np.vstack([np.column_stack([i, i + 1, i + nx + 1]), np.column_stack([i, i + nx + 1, i + nx])])
    return TriangleMesh(v, t.astype(np.int32), np.full(len(t), label, np.int32))


class RayScene:
    """Open3D BVH ray caster over a :class:`TriangleMesh`."""

    def __init__(self, mesh: TriangleMesh) -> None:
        o3d = open3d()
        self._o3d = o3d
        self.mesh = mesh
        self.scene = o3d.t.geometry.RaycastingScene()
        if mesh.n_triangles:
            self.scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                                     o3d.core.Tensor(mesh.triangles.astype(np.uint32)))

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest hit along each ray. Returns t_hit (n,) (inf: none), primitive id (n,), normal (n, 3).

        ``directions`` need not be unit vectors; t_hit is in units of their length.
        """
        rays = np.hstack([np.asarray(origins, np.float32).reshape(-1, 3),
                          np.asarray(directions, np.float32).reshape(-1, 3)])
        if self.mesh.n_triangles == 0 or len(rays) == 0:
            n = len(rays)
            return np.full(n, np.inf), np.full(n, -1), np.zeros((n, 3))
        ans = self.scene.cast_rays(self._o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy().astype(float)
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        prim[~np.isfinite(t)] = -1
        return t, prim, ans["primitive_normals"].numpy().astype(float)

    def blocked(self, origins: np.ndarray, directions: np.ndarray, t_far: float | np.ndarray = np.inf,
                t_near: float = 1e-3) -> np.ndarray:
        """Whether each ray hits something between t_near and t_far (``directions`` unit)."""
        t, _, _ = self.cast(np.asarray(origins) + t_near * np.asarray(directions), directions)
        return t < (np.asarray(t_far) - t_near)
