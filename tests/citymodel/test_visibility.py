"""Line-of-sight by ray casting (CityVisibility) against explicit geometry: the roof-edge
elevation atan((h - z) / d) of a box beside the antenna, its side edges, the far side of the
sky, an independent slab-method ray/box intersection, and the ECEF interface."""

from __future__ import annotations

import numpy as np
import pytest

from pgnss_graph.citymodel.footprints import Footprint, rectangle
from pgnss_graph.citymodel.visibility import CityVisibility
from pgnss_graph.frames import EnuFrame, azimuth_elevation

D, W, L, H = 20.0, 15.0, 40.0, 30.0           # box from x = D to D + W, y in [-L/2, L/2], 30 m tall
ANT = np.array([0.0, 0.0, 1.5])
BOX = Footprint(np.array([[D, -L / 2], [D + W, -L / 2], [D + W, L / 2], [D, L / 2]]), 0.0, H, "box")
DELTA = np.deg2rad(0.02)                      # 7 mm at the wall: far above float32 ray precision


def _dirs(az: np.ndarray, el: np.ndarray) -> np.ndarray:
    """ENU unit vectors; azimuth from north, clockwise."""
    az, el = np.broadcast_arrays(np.asarray(az, float), np.asarray(el, float))
    return np.column_stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def _slab_hit(o: np.ndarray, d: np.ndarray, centre, length, width, yaw, z0, z1):
    """Independent ray/oriented-box intersection (Kay-Kajiya slabs in the box frame).

    Returns (hit, margin): margin is how far (ray parameter, metres for unit d) the entry/exit
    interval is from being empty; |margin| small means a grazing ray."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    ctr = np.array([centre[0], centre[1], 0.0])
    ol = (o - ctr) @ R            # rows: R^T (o - c)
    dl = d @ R
    lo = np.array([-length / 2, -width / 2, z0])
    hi = np.array([length / 2, width / 2, z1])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - ol) / dl, (hi - ol) / dl
    inside_slab = (ol >= lo) & (ol <= hi)
    t1 = np.where(dl == 0, np.where(inside_slab, -np.inf, np.inf), t1)
    t2 = np.where(dl == 0, np.where(inside_slab, np.inf, -np.inf), t2)
    tmin = np.max(np.minimum(t1, t2), axis=1)
    tmax = np.min(np.maximum(t1, t2), axis=1)
    tmin = np.maximum(tmin, 0.0)
    return tmax > tmin, tmax - tmin


def test_roof_edge_threshold_elevation():
    vis = CityVisibility([BOX])
    z = ANT[2] + vis.margin_m                       # the ray starts margin_m above the antenna
    el_edge = np.arctan2(H - z, D)
    el = np.array([el_edge - DELTA, el_edge + DELTA, el_edge - 0.2, el_edge + 0.2])
    blocked = vis.blocked(ANT, _dirs(np.full(4, np.pi / 2), el))   # due east, at the box
    assert blocked.tolist() == [True, False, True, False]
    # the same construction without the margin: atan(h / d) measured from the antenna itself
    vis0 = CityVisibility([BOX], margin_m=0.0)
    el0 = np.arctan2(H - ANT[2], D)
    assert vis0.blocked(ANT, _dirs([np.pi / 2] * 2, [el0 - DELTA, el0 + DELTA])).tolist() == [True, False]
    # and from the ground (antenna at z = 0): exactly atan(h / d)
    g = np.zeros(3)
    eg = np.arctan(H / D)
    assert vis0.blocked(g, _dirs([np.pi / 2] * 2, [eg - DELTA, eg + DELTA])).tolist() == [True, False]


@pytest.mark.parametrize("az_off", [-0.6, -0.3, 0.0, 0.3, 0.6])
def test_roof_edge_threshold_at_oblique_azimuths(az_off):
    # toward the wall at azimuth 90 deg + az_off the horizontal distance to the wall x = D is
    # D / cos(az_off); the edge elevation follows
    vis = CityVisibility([BOX], margin_m=0.0)
    az = np.pi / 2 + az_off
    dist = D / np.cos(az_off)
    assert abs(dist * np.sin(az_off)) < L / 2    # the line meets the wall within its length
    el_edge = np.arctan2(H - ANT[2], dist)
    assert vis.blocked(ANT, _dirs([az, az], [el_edge - DELTA, el_edge + DELTA])).tolist() == [True, False]


def test_side_edges_of_the_wall():
    vis = CityVisibility([BOX], margin_m=0.0)
    az_n = np.arctan2(D, L / 2)                   # the north corner (D, L/2), azimuth from north
    az_s = np.pi - az_n                            # the south corner (D, -L/2)
    el = 0.2                                       # well under the roof edge
    d = 1e-4                                       # 2.5 mm at the corner
    got = vis.blocked(ANT, _dirs([az_n + d, az_n - d, az_s - d, az_s + d], [el] * 4))
    assert got.tolist() == [True, False, True, False]


def test_the_other_half_of_the_sky_is_clear():
    vis = CityVisibility([BOX])
    az, el = np.meshgrid(np.linspace(np.pi + 0.01, 2 * np.pi - 0.01, 60), np.linspace(0.0, 1.5, 25))
    assert not vis.blocked(ANT, _dirs(az.ravel(), el.ravel())).any()
    # and the zenith, and anything above the roof edge toward the box
    assert not vis.blocked(ANT, _dirs([0.0], [np.pi / 2]))[0]


def test_two_buildings_the_taller_farther_one_decides():
    far = Footprint(rectangle(D + W + 30.0, 0.0, 10.0, 60.0), 0.0, 90.0, "tower")
    vis = CityVisibility([BOX, far], margin_m=0.0)
    e_near = np.arctan2(H - ANT[2], D)
    e_far = np.arctan2(90.0 - ANT[2], D + W + 25.0)   # near face of the tower at x = 60
    assert e_far > e_near
    got = vis.blocked(ANT, _dirs([np.pi / 2] * 3, [e_near + DELTA, e_far - DELTA, e_far + DELTA]))
    assert got.tolist() == [True, True, False]   # clears the box, still hits the tower


def test_agrees_with_an_independent_ray_box_intersection():
    rng = np.random.default_rng(7)
    boxes = [((30.0, 0.0), 15.0, 40.0, 0.0, 0.0, 30.0), ((-25.0, 20.0), 20.0, 12.0, 0.5, 0.0, 55.0),
             ((0.0, -35.0), 50.0, 10.0, -0.2, 2.0, 18.0), ((-10.0, 45.0), 8.0, 8.0, 1.0, 0.0, 80.0)]
    fps = [Footprint(rectangle(c[0], c[1], ln, wd, yaw), z0, z1, f"b{k}")
           for k, (c, ln, wd, yaw, z0, z1) in enumerate(boxes)]
    vis = CityVisibility(fps, margin_m=0.0)
    n = 3000
    az, el = rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(0.0, 1.0, n))  # uniform on the sky
    d = _dirs(az, el)
    n_blocked = 0
    for ant in (np.array([0.0, 0.0, 1.5]), np.array([5.0, 10.0, 1.5]), np.array([-5.0, -20.0, 10.0])):
        ref = np.zeros(n, bool)
        margin = np.full(n, np.inf)
        for c, ln, wd, yaw, z0, z1 in boxes:
            hit, m = _slab_hit(ant, d, c, ln, wd, yaw, z0, z1)
            ref |= hit
            margin = np.minimum(margin, np.abs(m))
        clear_cut = margin > 1e-3
        got = vis.blocked(ant, d)
        assert clear_cut.mean() > 0.99
        assert np.array_equal(got[clear_cut], ref[clear_cut])
        n_blocked += int(ref.sum())
    assert n_blocked > 500                          # the comparison covers both outcomes


def test_one_antenna_per_ray():
    vis = CityVisibility([BOX], margin_m=0.0)
    ants = np.array([[0.0, 0.0, 1.5], [-100.0, 0.0, 1.5], [0.0, 0.0, H + 1.0]])
    got = vis.blocked(ants, _dirs([np.pi / 2] * 3, [0.3] * 3))
    # at 0.3 rad: from x = 0 the wall top is 1.5 + 20 tan(0.3) = 7.7 m < 30 m: blocked;
    # from x = -100: 1.5 + 120 tan(0.3) = 38.6 m > 30 m: clear; above the roof: clear
    assert 1.5 + D * np.tan(0.3) < H < 1.5 + (D + 100.0) * np.tan(0.3)
    assert got.tolist() == [True, False, False]


def test_empty_map_blocks_nothing():
    vis = CityVisibility([])
    assert vis.n_buildings == 0
    assert not vis.blocked(ANT, _dirs([0.0, 1.0], [0.1, 0.5])).any()


def test_ecef_interface_matches_the_enu_construction():
    frame = EnuFrame.at_geodetic(np.deg2rad(22.3), np.deg2rad(114.17), 5.0)
    vis = CityVisibility([BOX])
    ant_ecef = frame.to_ecef(ANT)
    z = ANT[2] + vis.margin_m
    el_edge = np.arctan2(H - z, D)
    el = np.array([el_edge - 2 * DELTA, el_edge + 2 * DELTA, 0.5, 0.5])
    az = np.array([np.pi / 2, np.pi / 2, 3 * np.pi / 2, np.pi / 2 + 0.1])
    sats = frame.to_ecef(ANT + 2.02e7 * _dirs(az, el))     # GPS orbit distance
    # the ECEF geometry has the intended azimuth/elevation at the antenna (the antenna is 1.5 m
    # from the frame origin, so its local ENU axes are the frame's to 1e-6 rad)
    a2, e2 = azimuth_elevation(ant_ecef, sats)
    assert a2 == pytest.approx(az, abs=1e-6) and e2 == pytest.approx(el, abs=1e-6)
    got = vis.blocked_ecef(frame, ant_ecef, sats)
    assert got.tolist() == [True, False, False, True]
    assert np.array_equal(got, vis.blocked(ANT, _dirs(az, el)))
