"""The ``physics: wave1`` option set reproduces the wave-1 simulator byte for byte (digests of a
tiny data set measured on the wave-1 code, commit 0037d7a), and the preset fills in only what a
file leaves out."""

import hashlib

import pytest

from pgnss_graph.sim.scenario import Physics, SignalModel, load_scenario
from pgnss_graph.sim.simulate import simulate
from tests.sim.conftest import tiny_scenario, with_physics

WAVE1_SHA256_16 = {"rover.obs": "945c3441ecab9d6c", "base.obs": "a11352bd77c70797",
                   "nav.rnx": "a4e2f942a1f7588f", "truth.csv": "27a37298285d7623",
                   "truth.tum": "44b7d7dbcfc56604", "city.geojson": "e681a6ab118077f2",
                   "truth_world.ply": "b9ab990ee44cdd0d", "sensors/sensors.db3": "0c324fdef8f34673"}


def test_preset_fills_only_what_the_file_leaves_out(tmp_path):
    sc = load_scenario("urban_canyon_wave1")
    assert sc.physics == Physics.WAVE1 and sc.gnss.signal_model == SignalModel.SHORTEST_PATH
    assert sc.city.terrain_max_grade == 0.0 and sc.imu.ahrs.heading == "near_truth"
    p = tmp_path / "s.yaml"
    p.write_text("physics: wave1\ncity: {terrain_max_grade: 0.05}\n")
    sc = load_scenario(p)
    assert sc.city.terrain_max_grade == 0.05 and sc.gnss.signal_model == SignalModel.SHORTEST_PATH
    # issue 14's physics is the default: a file that names none gets it
    cur = load_scenario("urban_canyon")
    assert cur.physics == Physics.CURRENT
    assert cur.gnss.signal_model == SignalModel.RECEIVED_POWER and cur.city.terrain_max_grade == 0.08
    assert cur.imu.ahrs.heading == "gyro_mag"


@pytest.mark.parametrize("via", ["fields", "preset"])
def test_wave1_reproduces_the_wave1_simulator(tmp_path, via):
    sc = tiny_scenario()
    if via == "fields":  # from issue 14's physics, the three keys alone bring wave 1 back
        sc = with_physics(sc, "current")
        sc.gnss.signal_model = "shortest_path"
        sc.city.terrain_max_grade = 0.0
        sc.imu.ahrs.heading = "near_truth"
    elif via == "preset":
        sc = with_physics(sc, "wave1")
    out = tmp_path / "ds"
    simulate(sc, out)
    got = {f: hashlib.sha256((out / f).read_bytes()).hexdigest()[:16] for f in WAVE1_SHA256_16}
    assert got == WAVE1_SHA256_16
