"""The true world of the simulator: street grid, buildings with podiums and towers, facade
detail, trees, street furniture and parked cars.

This is what signals and beams meet. It carries everything a map lacks (facade detail, trees,
parked cars, the tower set back from its podium), so that map-based methods are tested against
the imperfect map they would have in reality (``citymap``).

Labels of mesh triangles: 0 ground, 1 building, 2 facade detail, 3 street furniture,
4 parked car, 5 foliage (tree crowns; in the LiDAR scene and a GNSS attenuation scene only).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..citymodel.footprints import Footprint, read_geojson, rectangle
from ..citymodel.mesh import TriangleMesh, Walls, boxes, extrude, ground_plane, height_field
from ..frames import EnuFrame
from .scenario import City, CityLayout
from .terrain import Terrain, flat_terrain

GROUND, BUILDING, FACADE, FURNITURE, PARKED_CAR, FOLIAGE, MOVING_VEHICLE = range(7)
LABEL_NAMES = {GROUND: "ground", BUILDING: "building", FACADE: "facade detail",
               FURNITURE: "street furniture", PARKED_CAR: "parked car", FOLIAGE: "foliage",
               MOVING_VEHICLE: "moving vehicle"}


@dataclass
class Street:
    """A straight street: along ``axis`` ('x' runs east-west at y = ``coord``)."""

    axis: str
    coord_m: float
    width_m: float
    start_m: float
    end_m: float

    @property
    def length_m(self) -> float:
        return self.end_m - self.start_m


@dataclass
class StreetGrid:
    """Street centre lines: x_streets run north-south at x = coordinate, y_streets east-west."""

    x_coords_m: np.ndarray
    x_widths_m: np.ndarray
    y_coords_m: np.ndarray
    y_widths_m: np.ndarray

    def streets(self) -> list[Street]:
        x0, x1 = self.x_coords_m[0] - 30.0, self.x_coords_m[-1] + 30.0
        y0, y1 = self.y_coords_m[0] - 30.0, self.y_coords_m[-1] + 30.0
        out = [Street("y", float(x), float(w), y0, y1) for x, w in zip(self.x_coords_m, self.x_widths_m)]
        out += [Street("x", float(y), float(w), x0, x1) for y, w in zip(self.y_coords_m, self.y_widths_m)]
        return out

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (float(self.x_coords_m[0]), float(self.x_coords_m[-1]),
                float(self.y_coords_m[0]), float(self.y_coords_m[-1]))


@dataclass
class TrueWorld:
    """Everything physical in the scenario except moving vehicles.

    Attributes
    ----------
    buildings : extruded footprints (podiums and towers are separate prisms)
    building_of : (n_buildings,) index of the building (lot) each prism belongs to
    walls : vertical faces of all building prisms (for specular reflections)
    solid : buildings + facade detail + furniture + parked cars + ground (blocks signals)
    foliage : tree crowns (attenuate signals, reflect laser beams)
    grid : the street grid (None for GeoJSON cities)
    terrain : the ground's height field (buildings stand on it, each at the lowest ground under
        its lot; the uphill side is buried as on a real slope)
    """

    buildings: list[Footprint]
    building_of: np.ndarray
    walls: Walls
    solid: TriangleMesh
    foliage: TriangleMesh
    grid: StreetGrid | None
    lots: list[Footprint] = field(default_factory=list)
    terrain: Terrain = field(default_factory=flat_terrain)

    @property
    def lidar_mesh(self) -> TriangleMesh:
        return TriangleMesh.merge([self.solid, self.foliage])


def make_grid(cfg: City, rng: np.random.Generator) -> StreetGrid:
    def axis(n_blocks: int) -> tuple[np.ndarray, np.ndarray]:
        widths = rng.uniform(*cfg.street_width_m, size=n_blocks + 1)
        blocks = rng.uniform(*cfg.block_size_m, size=n_blocks)
        coords = [0.0]
        for i in range(n_blocks):
            coords.append(coords[-1] + widths[i] / 2 + blocks[i] + widths[i + 1] / 2)
        return np.array(coords), widths

    xs, xw = axis(cfg.n_blocks_east)
    ys, yw = axis(cfg.n_blocks_north)
    return StreetGrid(xs, xw, ys, yw)


def _building_height(cfg: City, rng: np.random.Generator) -> float:
    h = cfg.height_median_m * np.exp(cfg.height_sigma_log * rng.standard_normal())
    return float(np.clip(h, *cfg.height_range_m))


def _grid_lots(cfg: City, grid: StreetGrid, rng: np.random.Generator) -> list[tuple[np.ndarray, float]]:
    """Building lots (rectangle corners, total height) in every block, 3 m behind the kerb."""
    lots = []
    sidewalk = 3.0
    for i in range(len(grid.x_coords_m) - 1):
        x0 = grid.x_coords_m[i] + grid.x_widths_m[i] / 2 + sidewalk
        x1 = grid.x_coords_m[i + 1] - grid.x_widths_m[i + 1] / 2 - sidewalk
        for j in range(len(grid.y_coords_m) - 1):
            y0 = grid.y_coords_m[j] + grid.y_widths_m[j] / 2 + sidewalk
            y1 = grid.y_coords_m[j + 1] - grid.y_widths_m[j + 1] / 2 - sidewalk
            # Split the block into buildings along its longer side, in two rows when deep.
            k = int(rng.integers(cfg.buildings_per_block[0], cfg.buildings_per_block[1] + 1))
            along_x = (x1 - x0) >= (y1 - y0)
            lo, hi = (x0, x1) if along_x else (y0, y1)
            cuts = np.sort(rng.uniform(0.15, 0.85, size=k - 1)) if k > 1 else np.zeros(0)
            edges = np.concatenate([[lo], lo + cuts * (hi - lo), [hi]])
            rows = 2 if (min(x1 - x0, y1 - y0) > 45.0 and rng.random() < 0.6) else 1
            olo, ohi = (y0, y1) if along_x else (x0, x1)
            omid = 0.5 * (olo + ohi)
            for a, b in zip(edges[:-1], edges[1:]):
                gap = rng.uniform(0.0, 2.0)
                a2, b2 = a + gap / 2, b - gap / 2
                if b2 - a2 < 8.0:
                    continue
                spans = [(olo, ohi)] if rows == 1 else [(olo, omid - 1.0), (omid + 1.0, ohi)]
                for c, d in spans:
                    if along_x:
                        xy = np.array([[a2, c], [b2, c], [b2, d], [a2, d]])
                    else:
                        xy = np.array([[c, a2], [d, a2], [d, b2], [c, b2]])
                    lots.append((xy, _building_height(cfg, rng)))
    return lots


def _podium_and_tower(xy: np.ndarray, height: float, cfg: City, rng: np.random.Generator,
                      ident: str) -> list[Footprint]:
    """A Hong Kong-style building: a podium on the whole lot and a tower set back from it."""
    pod = float(rng.uniform(*cfg.podium_height_m))
    if height < pod + 10.0:
        return [Footprint(xy, 0.0, height, ident, "building")]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    sb = rng.uniform(*cfg.tower_setback_m, size=4)
    tlo, thi = lo + sb[:2], hi - sb[2:]
    if np.any(thi - tlo < 6.0):
        return [Footprint(xy, 0.0, height, ident, "building")]
    tower = np.array([[tlo[0], tlo[1]], [thi[0], tlo[1]], [thi[0], thi[1]], [tlo[0], thi[1]]])
    return [Footprint(xy, 0.0, pod, ident + "-podium", "podium"),
            Footprint(tower, pod, height, ident + "-tower", "tower")]


def _facade_details(walls: Walls, ground: np.ndarray, cfg: City, rng: np.random.Generator) -> TriangleMesh:
    """Signboards, air conditioners, balconies: small boxes on the walls, mostly low down
    (``ground``: (n_walls,) the height the wall's building stands on)."""
    cen, size, yaw = [], [], []
    for w in range(len(walls)):
        length = walls.length_m[w]
        z_top = min(walls.z1[w], ground[w] + 40.0)
        z_bot = walls.z0[w] + 2.5
        if z_top <= z_bot or length < 3.0:
            continue
        area = length * (z_top - z_bot)
        n = rng.poisson(cfg.facade_details_per_100m2 * area / 100.0)
        if n == 0:
            continue
        d = walls.direction[w]
        nrm = walls.normal[w]
        along = rng.uniform(0.5, length - 0.5, size=n)
        z = rng.uniform(z_bot, z_top, size=n)
        signboard = rng.random(n) < 0.3  # Hong Kong signboards stick far out over the street
        depth = np.where(signboard, rng.uniform(1.5, 3.5, n), rng.uniform(0.4, 1.0, n))
        wide = np.where(signboard, rng.uniform(0.3, 0.6, n), rng.uniform(1.0, 3.0, n))
        tall = np.where(signboard, rng.uniform(1.0, 3.0, n), rng.uniform(0.4, 1.2, n))
        base = np.column_stack([walls.p0[w][None, :] + along[:, None] * d[None, :2], z])
        c = base + (depth / 2)[:, None] * nrm[None, :]
        # Box length along the wall normal for signboards (they project), along the wall otherwise.
        wall_yaw = np.arctan2(d[1], d[0])
        yaws = np.where(signboard, wall_yaw + np.pi / 2, wall_yaw)
        lengths = np.where(signboard, depth, wide)
        widths = np.where(signboard, wide, depth)
        cen.append(c)
        size.append(np.column_stack([lengths, widths, tall]))
        yaw.append(yaws)
    if not cen:
        return TriangleMesh.empty()
    return boxes(np.vstack(cen), np.vstack(size), np.concatenate(yaw), FACADE)


def _pilasters(walls: Walls, cfg: City, rng: np.random.Generator) -> TriangleMesh:
    """Facade articulation: columns and window bays that stand out of the wall plane.

    Real facades are not flat: structural columns every few metres and recessed window bays
    give a LiDAR the along-street structure that keeps scan matching from sliding along walls.
    """
    cen, size, yaw = [], [], []
    for w in range(len(walls)):
        length = walls.length_m[w]
        if length < 6.0 or cfg.pilaster_spacing_m[1] <= 0:
            continue
        pos = []
        a = rng.uniform(0.5, cfg.pilaster_spacing_m[0])
        while a < length - 0.5:
            pos.append(a)
            a += rng.uniform(*cfg.pilaster_spacing_m)
        if not pos:
            continue
        pos = np.array(pos)
        d, nrm = walls.direction[w], walls.normal[w]
        depth = rng.uniform(0.3, 1.2, pos.size)
        width = rng.uniform(0.5, 1.5, pos.size)
        z0, z1 = walls.z0[w], walls.z1[w]
        base = np.column_stack([walls.p0[w][None, :] + pos[:, None] * d[None, :2],
                                np.full(pos.size, 0.5 * (z0 + z1))])
        cen.append(base + (depth / 2)[:, None] * nrm[None, :])
        size.append(np.column_stack([width, depth, np.full(pos.size, z1 - z0)]))
        yaw.append(np.full(pos.size, np.arctan2(d[1], d[0])))
    if not cen:
        return TriangleMesh.empty()
    return boxes(np.vstack(cen), np.vstack(size), np.concatenate(yaw), FACADE)


def _floor_bands(walls: Walls, ground: np.ndarray, cfg: City, rng: np.random.Generator) -> TriangleMesh:
    """Horizontal facade structure: floor slabs/balcony bands every storey and street canopies.

    With pilasters they make the facade a grid, as real ones are; a facade with no horizontal
    structure leaves a scan matcher's height and pitch constrained by the road surface alone.
    Bands are modelled up to ``band_max_height_m`` (above it a vehicle LiDAR sees nothing).
    """
    cen, size, yaw = [], [], []
    for w in range(len(walls)):
        length = walls.length_m[w]
        if length < 4.0 or rng.random() > cfg.band_probability:
            continue
        d, nrm = walls.direction[w], walls.normal[w]
        mid = walls.p0[w] + 0.5 * length * d[:2]
        z_lo, z_hi = walls.z0[w] + 3.0, min(walls.z1[w] - 0.5, ground[w] + cfg.band_max_height_m)
        storey = rng.uniform(3.0, 3.6)
        zs = np.arange(z_lo, z_hi, storey)
        if zs.size:
            depth = rng.uniform(0.2, 0.7)
            c = np.column_stack([np.repeat(mid[None, :], zs.size, 0), zs]) + depth / 2 * nrm
            cen.append(c)
            size.append(np.column_stack([np.full(zs.size, length), np.full(zs.size, depth),
                                         np.full(zs.size, rng.uniform(0.25, 0.5))]))
            yaw.append(np.full(zs.size, np.arctan2(d[1], d[0])))
        if walls.z0[w] == ground[w] and rng.random() < 0.4:  # canopy over the pavement
            depth = rng.uniform(1.5, 2.5)
            cen.append(np.array([[*mid, ground[w] + rng.uniform(3.5, 4.5)]]) + depth / 2 * nrm)
            size.append(np.array([[length * rng.uniform(0.5, 1.0), depth, 0.3]]))
            yaw.append(np.array([np.arctan2(d[1], d[0])]))
    if not cen:
        return TriangleMesh.empty()
    return boxes(np.vstack(cen), np.vstack(size), np.concatenate(yaw), FACADE)


def _kerbside(grid: StreetGrid, cfg: City, rng: np.random.Generator, terrain: Terrain,
              building_clearance: float | None = None) -> tuple[TriangleMesh, TriangleMesh]:
    """Trees, lamp posts, bus shelters and parked cars along the kerbs (standing on the terrain)."""
    solid_c, solid_s, solid_y, solid_l = [], [], [], []
    crowns_c, crowns_s = [], []
    for st in grid.streets():
        length = st.length_m
        for side in (-1.0, 1.0):
            kerb = st.coord_m + side * (st.width_m / 2 + 1.0)  # on the pavement
            def put(n_per_100m: float, st=st, length=length) -> np.ndarray:
                n = rng.poisson(n_per_100m * length / 100.0)
                s = np.sort(rng.uniform(st.start_m, st.end_m, size=n))
                return s[~_in_crossing(grid, st, s)]
            for s in put(cfg.trees_per_100m):
                p = _street_point(st, s, kerb)
                solid_c.append([*p, 1.6])
                solid_s.append([0.35, 0.35, 3.2])
                solid_y.append(0.0)
                solid_l.append(FURNITURE)
                r = rng.uniform(2.0, 3.0)
                crowns_c.append([*p, 3.2 + r])
                crowns_s.append([2 * r, 2 * r, rng.uniform(2.5, 4.0)])
            for s in put(cfg.street_furniture_per_100m):
                p = _street_point(st, s, kerb)
                if rng.random() < 0.15:  # bus shelter
                    solid_c.append([*p, 1.3])
                    solid_s.append([3.5, 1.5, 2.6] if st.axis == "x" else [1.5, 3.5, 2.6])
                else:  # lamp post / sign pole
                    solid_c.append([*p, 3.5])
                    solid_s.append([0.2, 0.2, 7.0])
                solid_y.append(0.0)
                solid_l.append(FURNITURE)
            if st.width_m >= cfg.parking_min_street_width_m:
                lane = st.coord_m + side * (st.width_m / 2 - 1.2)
                for s in put(cfg.parked_cars_per_100m):
                    p = _street_point(st, s, lane)
                    solid_c.append([*p, 0.75])
                    solid_s.append([4.5, 1.8, 1.5] if st.axis == "x" else [1.8, 4.5, 1.5])
                    solid_y.append(0.0)
                    solid_l.append(PARKED_CAR)
    meshes = []
    if not terrain.flat:
        for c in (solid_c, crowns_c):
            if c:
                arr = np.array(c)
                arr[:, 2] += terrain.height_m(arr[:, :2])
                c[:] = arr.tolist()
    if solid_c:
        lab = np.array(solid_l)
        for label in (FURNITURE, PARKED_CAR):
            m = lab == label
            if np.any(m):
                meshes.append(boxes(np.array(solid_c)[m], np.array(solid_s)[m], np.array(solid_y)[m],
                                    label))
    crowns = (boxes(np.array(crowns_c), np.array(crowns_s), np.zeros(len(crowns_c)), FOLIAGE)
              if crowns_c else TriangleMesh.empty())
    return TriangleMesh.merge(meshes), crowns


def _in_crossing(grid: StreetGrid, st: Street, s: np.ndarray) -> np.ndarray:
    """Positions along ``st`` that fall inside a crossing street (plus a 2 m margin)."""
    coords, widths = ((grid.x_coords_m, grid.x_widths_m) if st.axis == "x"
                      else (grid.y_coords_m, grid.y_widths_m))
    d = np.abs(s[:, None] - coords[None, :])
    return np.any(d < widths[None, :] / 2 + 2.0, axis=1)


def _street_point(st: Street, s: float, lateral: float) -> tuple[float, float]:
    return (s, lateral) if st.axis == "x" else (lateral, s)


def _ground(x0: float, x1: float, y0: float, y1: float, pad: float, cfg: City,
            rng: np.random.Generator, terrain: Terrain) -> TriangleMesh:
    """Ground: the terrain with a rough height field over the city (roads are not perfect
    planes: without texture, the LiDAR's ground rings move with the sensor and bias scan
    matching towards standing still), and a coarser surface (flat: a plane) beyond it."""
    if terrain.flat:
        outer = ground_plane(x0 - pad, x1 + pad, y0 - pad, y1 + pad, 0.0 if cfg.ground_roughness_m <= 0
                             else -0.05, GROUND)
    else:
        # 10 m cells: the terrain's curvature (wavelengths >= hundreds of metres) departs from
        # its linear interpolation by about a centimetre, well under the 5 cm drop.
        sp_o = 10.0
        nxo = int(np.ceil((x1 - x0 + 2 * pad) / sp_o)) + 1
        nyo = int(np.ceil((y1 - y0 + 2 * pad) / sp_o)) + 1
        gx, gy = np.meshgrid(x0 - pad + sp_o * np.arange(nxo), y0 - pad + sp_o * np.arange(nyo))
        ho = terrain.height_m(np.stack([gx, gy], axis=-1)) - (0.05 if cfg.ground_roughness_m > 0 else 0.0)
        outer = height_field(x0 - pad, x0 - pad + sp_o * (nxo - 1), y0 - pad, y0 - pad + sp_o * (nyo - 1),
                             sp_o, ho, GROUND)
    if cfg.ground_roughness_m <= 0:
        return outer
    sp = cfg.ground_grid_m
    m = 40.0
    nx = int(np.ceil((x1 - x0 + 2 * m) / sp)) + 1
    ny = int(np.ceil((y1 - y0 + 2 * m) / sp)) + 1
    h = rng.standard_normal((ny, nx))
    # Smooth (3 x 3 box twice) so that bumps are correlated over a few metres, then scale.
    for _ in range(2):
        hp = np.pad(h, 1, mode="edge")
        h = sum(hp[1 + dy:ny + 1 + dy, 1 + dx:nx + 1 + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)) / 9.0
    h *= cfg.ground_roughness_m / max(h.std(), 1e-12)
    h[[0, -1], :] = 0.0
    h[:, [0, -1]] = 0.0
    if not terrain.flat:
        gx, gy = np.meshgrid(x0 - m + sp * np.arange(nx), y0 - m + sp * np.arange(ny))
        h = h + terrain.height_m(np.stack([gx, gy], axis=-1))
    inner = height_field(x0 - m, x0 - m + sp * (nx - 1), y0 - m, y0 - m + sp * (ny - 1), sp, h, GROUND)
    # The outer surface has a hole-free overlap under the height field (rays hit the nearer one).
    return TriangleMesh.merge([inner, outer])


def build_world(cfg: City, rng: np.random.Generator, frame: EnuFrame | None = None,
                terrain: Terrain | None = None) -> TrueWorld:
    """Generate the true world of a scenario (deterministic for a given generator state).

    ``terrain``: the ground's height field (None: flat); every building stands at the lowest
    ground under its lot, street furniture and trees at the ground under them."""
    terrain = terrain if terrain is not None else flat_terrain()
    if cfg.layout == CityLayout.GEOJSON:
        if frame is None:
            raise ValueError("a GeoJSON city needs the scenario's ENU frame")
        buildings = read_geojson(cfg.footprints_file, frame)
        building_of = np.arange(len(buildings))
        grid = None
        lots = list(buildings)
    else:
        grid = make_grid(cfg, rng)
        buildings, owner, lots = [], [], []
        if cfg.layout == CityLayout.GRID:
            for k, (xy, h) in enumerate(_grid_lots(cfg, grid, rng)):
                parts = _podium_and_tower(xy, h, cfg, rng, f"b{k:03d}")
                buildings += parts
                owner += [k] * len(parts)
                lots.append(Footprint(xy, 0.0, h, f"b{k:03d}", "building"))
        else:  # open sky: a ring of low buildings far from every road
            x0, x1, y0, y1 = grid.bounds
            c = cfg.open_clearance_m
            for k, (cx, cy) in enumerate([(x0 - c, y0 - c), (x1 + c, y0 - c), (x1 + c, y1 + c),
                                          (x0 - c, y1 + c)]):
                xy = rectangle(cx, cy, 40.0, 30.0)
                buildings.append(Footprint(xy, 0.0, 15.0, f"b{k:03d}", "building"))
                owner.append(k)
                lots.append(buildings[-1])
        building_of = np.array(owner, dtype=int)
    lot_ground = np.zeros(len(lots))
    if not terrain.flat:
        lot_ground = np.array([float(terrain.height_m(fp.xy_m).min()) for fp in lots])
        buildings = [Footprint(b.xy_m, b.base_m + lot_ground[k], b.top_m + lot_ground[k], b.ident, b.kind)
                     for b, k in zip(buildings, building_of)]
        lots = [Footprint(f.xy_m, f.base_m + g, f.top_m + g, f.ident, f.kind) for f, g in zip(lots, lot_ground)]
    bmesh, walls = extrude(buildings, BUILDING)
    wall_ground = lot_ground[building_of[walls.owner]] if len(walls) else np.zeros(0)
    if cfg.layout != CityLayout.OPEN:
        facade = TriangleMesh.merge([_facade_details(walls, wall_ground, cfg, rng), _pilasters(walls, cfg, rng),
                                     _floor_bands(walls, wall_ground, cfg, rng)])
    else:
        facade = TriangleMesh.empty()
    if grid is not None:
        furniture, crowns = _kerbside(grid, cfg, rng, terrain)
        x0, x1, y0, y1 = grid.bounds
    else:
        furniture, crowns = TriangleMesh.empty(), TriangleMesh.empty()
        allxy = np.vstack([b.xy_m for b in buildings]) if buildings else np.zeros((1, 2))
        x0, y0 = allxy.min(axis=0)
        x1, y1 = allxy.max(axis=0)
    pad = 400.0
    ground = _ground(x0, x1, y0, y1, pad, cfg, rng, terrain)
    solid = TriangleMesh.merge([ground, bmesh, facade, furniture])
    return TrueWorld(buildings, building_of, walls, solid, crowns, grid, lots, terrain)
