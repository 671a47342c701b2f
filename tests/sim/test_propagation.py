"""The simulator's propagation physics against independent computations: Fresnel coefficients
against their limits and energy identity, the knife-edge approximation against the exact Fresnel
integral, single and double reflections against explicit path-length constructions (and the
correction code's own implementation), and diffraction against the edge's geometry."""

import numpy as np
import pytest
from scipy.special import fresnel

from pgnss_graph.citymodel.footprints import Footprint
from pgnss_graph.citymodel.mesh import RayScene, extrude
from pgnss_graph.citymodel.reflection import shortest_free_reflection
from pgnss_graph.sim.propagation import (ETA, Antenna, FacadeReflector, Material, PathKind, fresnel_rhcp,
                                         knife_edge_loss_db, line_of_sight)

LAM = 0.1903


def _sky(n, rng, az_range=(0, 2 * np.pi), el_range_deg=(5, 85)):
    az = rng.uniform(*az_range, n)
    el = np.deg2rad(rng.uniform(*el_range_deg, n))
    return np.column_stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)]), el, az


def test_fresnel_limits_and_energy():
    eta = ETA[Material.CONCRETE]
    rr, rl = fresnel_rhcp(np.array([1.0]), eta)  # normal incidence: all cross-polar
    r = np.sqrt(eta)
    assert abs(rr[0]) < 1e-12 and abs(rl[0] - (r - 1) / (r + 1)) < 1e-12
    rr, rl = fresnel_rhcp(np.array([1e-6]), eta)  # grazing: all co-polar, sign reversed
    assert abs(rr[0] + 1) < 1e-4 and abs(rl[0]) < 1e-4
    c = np.linspace(0.01, 1, 50)
    rr, rl = fresnel_rhcp(c, ETA[Material.METAL])  # a conductor flips the hand at every angle
    assert np.allclose(np.abs(rr), 0, atol=1e-12) and np.allclose(np.abs(rl), 1, atol=1e-12)
    # Energy: the circular parts carry the mean of the linear parts' reflectances.
    for m in (Material.GLASS, Material.CONCRETE):
        e = ETA[m]
        rr, rl = fresnel_rhcp(c, e)
        root = np.sqrt(e - (1 - c ** 2))
        perp, par = (c - root) / (c + root), (e * c - root) / (e * c + root)
        assert np.allclose(np.abs(rr) ** 2 + np.abs(rl) ** 2, (np.abs(perp) ** 2 + np.abs(par) ** 2) / 2)
        # A lossless-ish dielectric reflects less than it transmits at normal incidence.
        assert np.all(np.abs(rl) < 0.5)


def test_knife_edge_against_the_fresnel_integral():
    v = np.linspace(-0.7, 4.0, 60)
    s, c = fresnel(v)  # int_0^v sin / cos(pi t^2 / 2)
    f = 0.5 * (1 + 1j) * ((0.5 - c) - 1j * (0.5 - s))  # field beyond an edge, relative to free space
    exact_db = -20 * np.log10(np.abs(f))
    assert np.max(np.abs(knife_edge_loss_db(v) - exact_db)) < 0.6  # ITU-R P.526 approximation
    assert abs(knife_edge_loss_db(np.array([0.0]))[0] - 6.0) < 0.1  # grazing the edge: half the field
    assert knife_edge_loss_db(np.array([-1.0]))[0] == 0.0


def _street():
    """Two facades facing each other across a 24 m street (x = 0 and x = 24), 40 m tall."""
    west = Footprint(np.array([[-30.0, -100.0], [0.0, -100.0], [0.0, 100.0], [-30.0, 100.0]]), 0.0, 40.0)
    east = Footprint(np.array([[24.0, -100.0], [54.0, -100.0], [54.0, 100.0], [24.0, 100.0]]), 0.0, 40.0)
    mesh, walls = extrude([west, east])
    return RayScene(mesh), walls


def _free(scene):
    return lambda o, d, t_far: ~scene.blocked(o, d, t_far)


def test_single_reflections_match_the_correction_code_and_the_image_formula():
    scene, walls = _street()
    a = np.array([8.0, 3.0, 1.8])
    rng = np.random.default_rng(1)
    s, el, _ = _sky(300, rng)
    refl = FacadeReflector(walls, np.full(len(walls), int(Material.CONCRETE)), 150.0, 0.0)
    ones = np.ones(len(s))
    p = refl.single(a, s, np.full(len(s), LAM), _free(scene), ones, ones * 0)
    assert p.sat.size > 50 and np.all(p.kind == PathKind.REFLECTED)
    # The correction code's shortest reflection is the minimum over ours (two separate codes).
    shortest = np.full(len(s), np.inf)
    np.minimum.at(shortest, p.sat, p.excess_m)
    theirs = shortest_free_reflection(a, s, walls, 150.0, _free(scene))
    assert np.allclose(shortest, theirs, equal_nan=False)
    # Image formula: off the west facade (x = 0, facing east) the excess is 2 * 8 m * s_x, for
    # satellites east (in front of it, behind the antenna).
    west = (s[p.sat, 0] > 0) & (np.abs(p.excess_m - 2 * 8.0 * s[p.sat, 0]) < 1e-9)
    assert west.sum() > 10


def test_double_reflection_between_facing_facades():
    scene, walls = _street()
    a = np.array([8.0, 3.0, 1.8])
    # A satellite east, low enough to be hidden by the east facade (40 m at 16 m: atan(38.2 / 16)
    # = 67 deg): its first bounce is on the west facade... which faces east, in front of it.
    az, el = np.deg2rad(90.0 + 20.0), np.deg2rad(40.0)
    s = np.array([[np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)]])
    refl = FacadeReflector(walls, np.full(len(walls), int(Material.METAL)), 150.0, 80.0)
    ant = Antenna(12.0)
    p = refl.paths(a, s, np.array([el]), np.array([LAM]), ant, _free(scene))
    dbl = p.kind == PathKind.REFLECTED2
    assert dbl.sum() >= 1
    # Explicit construction: satellite -> west facade (x = 0) -> east facade (x = 24) -> antenna.
    # Unfolded, the antenna's double image lies 2 * 24 m west: excess = 48 s_x... for the bounce
    # order west-then-east the image is at x = a_x - 2 * 24.
    sx = s[0, 0]
    expect = 2 * 24.0 * sx
    got = p.excess_m[dbl]
    assert np.any(np.abs(got - expect) < 1e-6)
    # Brute force: unfold explicitly, find both reflection points, sum the legs.
    a1 = np.array([2 * 24.0 - a[0], a[1], a[2]])  # mirrored in x = 24
    a2 = np.array([-a1[0], a1[1], a1[2]])  # then in x = 0
    t2 = -a2[0] / s[0, 0]
    p2 = a2 + t2 * s[0]
    u = (24.0 - p2[0]) / (a1[0] - p2[0])
    p1 = p2 + u * (a1 - p2)
    length = -s[0] @ p2 + np.linalg.norm(p1 - p2) + np.linalg.norm(a - p1)
    assert abs((length + s[0] @ a) - expect) < 1e-6 and 0 < p2[2] < 40 and 0 < p1[2] < 40
    # Two metal bounces keep the right hand: the power is the RHCP port's, times the roughness
    # of each bounce (both at the same incidence, |s_x| from the normal).
    g_r, _ = ant.amplitudes(np.array([el]))
    k = np.argmin(np.abs(got - expect))
    rough = np.exp(-8 * (np.pi * 0.005 * abs(sx) / LAM) ** 2)
    assert abs(abs(p.amp[dbl][k]) - g_r[0] * rough ** 2) < 1e-9


def test_single_metal_bounce_arrives_on_the_cross_polar_port():
    scene, walls = _street()
    a = np.array([8.0, 3.0, 1.8])
    el = np.deg2rad(60.0)  # high enough that the sky leg clears the west facade
    s = np.array([[-np.cos(el), 0.0, np.sin(el)]])  # west, in front of the east facade (x = 24)
    refl = FacadeReflector(walls, np.full(len(walls), int(Material.METAL)), 150.0, 0.0)
    ant = Antenna(12.0, 20.0, 3.0)
    p = refl.paths(a, s, np.array([el]), np.array([LAM]), ant, _free(scene))
    one = np.nonzero((p.kind == PathKind.REFLECTED) & (np.abs(p.excess_m - 2 * 16.0 * np.cos(el)) < 1e-9))[0]
    assert one.size == 1
    _, g_l = ant.amplitudes(np.array([el]))
    rough = np.exp(-8 * (np.pi * 0.005 * np.cos(el) / LAM) ** 2)
    assert abs(abs(p.amp[one[0]]) - g_l[0] * rough) < 1e-9


@pytest.mark.parametrize("below_deg", [0.3, 1.2, 3.5])
def test_diffraction_over_a_roof_edge(below_deg):
    # One building north of the antenna: its south wall 20 m away, roof 30 m above the antenna.
    fp = Footprint(np.array([[-200.0, 20.0], [200.0, 20.0], [200.0, 60.0], [-200.0, 60.0]]), 0.0, 31.8)
    mesh, _ = extrude([fp])
    scene = RayScene(mesh)
    a = np.array([0.0, 0.0, 1.8])
    edge_el = np.arctan2(30.0, 20.0)
    el = edge_el - np.deg2rad(below_deg)
    s = np.array([[0.0, np.cos(el), np.sin(el)], [0.0, np.cos(edge_el + 0.05), np.sin(edge_el + 0.05)]])
    ant = Antenna(12.0)

    def hit(o, d):
        t, _, _ = scene.cast(o, d)
        return np.where(t > 1e-3, t, np.inf)

    p, blocked = line_of_sight(a, s, np.array([el, edge_el + 0.05]), np.full(2, LAM), ant, hit)
    assert blocked.tolist() == [True, False]
    k = int(np.nonzero(p.sat == 0)[0][0])
    assert p.kind[k] == PathKind.DIFFRACTED
    g_r, _ = ant.amplitudes(np.array([el]))
    loss = -20 * np.log10(abs(p.amp[k]) / g_r[0])
    # Exact edge: theta = below_deg, d = distance along the ray to the wall plane.
    d = 20.0 / np.cos(el)
    exact = knife_edge_loss_db(np.deg2rad(below_deg) * np.sqrt(2 * d / LAM))
    # The probe rounds theta up to its next step: never less loss than the edge gives, and at
    # most the loss at the next step (steps 0.25 .. 8 deg).
    steps = np.array([0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0])
    nxt = steps[np.searchsorted(steps, below_deg)]
    d_hit = d  # the blocked ray meets the wall first
    upper = knife_edge_loss_db(np.deg2rad(nxt) * np.sqrt(2 * d_hit / LAM))
    assert exact - 1e-4 <= loss <= upper + 1e-4  # distances are cast in float32
    # The clear satellite 2.9 deg above the edge: no loss beyond the antenna pattern.
    k2 = int(np.nonzero(p.sat == 1)[0][0])
    assert p.kind[k2] == PathKind.LOS
