"""How often the simulator's tracked path differs from what the reflection correction assumes
(slow: on the built-in canyon's data set, shared with the other slow tests through the cache).

The correction (``citymodel.reflection.shortest_free_reflection``, used by perception's
model-based correction) takes the shortest valid single reflection; the simulator tracks the
strongest path (diffracted, single or double reflection, diffuse). At the true antenna and with
the true walls, the two must disagree on a real share of the NLOS signals, or the correction
would be judged against its own inverse.
"""

import csv

import numpy as np
import pytest

import pgnss_graph as pg
from pgnss_graph.citymodel.reflection import shortest_free_reflection
from pgnss_graph.gnss.ephemeris import satellite_states
from pgnss_graph.sim.scenario import load_scenario
from pgnss_graph.sim.simulate import true_world
from pgnss_graph.citymodel.mesh import RayScene

pytestmark = pytest.mark.slow


def test_tracked_paths_are_not_the_corrections_shortest_reflection():
    ds = pg.load_dataset(pg.config_path("run_urban_canyon.yaml"))
    d = ds.data.sim_dir
    sc = load_scenario(d / "scenario.yaml")
    frame = ds.frame
    world = true_world(sc)
    scene = RayScene(world.solid)
    truth = list(csv.DictReader(open(d / "truth.csv")))
    tracked = list(csv.DictReader(open(d / "satellites.csv")))
    rows = [r for r in tracked if r["state"] != "los"]
    tow0 = min(float(r["tow_s"]) for r in tracked)
    assert len(rows) > 200
    assert len(rows) >= 0.2 * len(tracked)  # issue 14: at least a fifth of the tracked signals NLOS
    differ = 0
    kinds = {}
    for r in rows:
        k = int(round((float(r["tow_s"]) - tow0) * sc.gnss.rate_hz))
        t = truth[k]
        a_ecef = np.array([float(t["x_m"]), float(t["y_m"]), float(t["z_m"])])
        st = satellite_states(ds.data.nav, np.array([r["sat"]]), np.array([int(t["gps_week"])]),
                              np.array([float(t["tow_s"]) - 0.075]))
        s = (st.pos_ecef_m[0] - a_ecef) @ frame.R_enu_ecef.T
        s /= np.linalg.norm(s)
        corr = shortest_free_reflection(frame.to_enu(a_ecef), s[None, :], world.walls,
                                        sc.gnss.max_reflection_distance_m,
                                        lambda o, dd, tf: ~scene.blocked(o, dd, tf))[0]
        same = np.isfinite(corr) and abs(corr - float(r["excess_m"])) < 1.0
        differ += not same
        kinds.setdefault(r["state"], [0, 0])
        kinds[r["state"]][0] += 1
        kinds[r["state"]][1] += not same
    share = differ / len(rows)
    print(f"NLOS signals whose tracked path is not the shortest single reflection: {share:.1%} of "
          f"{len(rows)}; by tracked path (n, differ): {kinds}")
    assert 0.2 <= share < 1.0
    # Where the receiver does track a single reflection, the shortest is often that one.
    n_r, d_r = kinds.get("nlos_reflected", [0, 0])
    assert n_r > 0 and d_r < n_r
