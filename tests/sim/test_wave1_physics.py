"""The ``physics: wave1`` option set reproduces the wave-1 simulator byte for byte (digests of a
tiny data set measured on the wave-1 code, commit 0037d7a), and the preset fills in only what a
file leaves out.

numpy picks its transcendental kernels by CPU (AVX2 or AVX-512), and they differ in the last
bit, which can move the last printed digit of one RINEX observation. So the RINEX files are
compared with the wave-1 files themselves (``data/wave1_tiny_*.obs``, whose digests are the
wave-1 digests: checked below) to one unit of each field's last digit, every other byte equal;
all other files by digest.
"""

import hashlib
import re
from pathlib import Path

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
    got = {f: _digest(out / f) for f in WAVE1_SHA256_16}
    for f in RINEX_REFERENCE:
        if got[f] != WAVE1_SHA256_16[f]:
            _assert_same_to_last_digit(out / f, RINEX_REFERENCE[f])
            got[f] = WAVE1_SHA256_16[f]
    assert got == WAVE1_SHA256_16


DATA = Path(__file__).parent / "data"
RINEX_REFERENCE = {"rover.obs": DATA / "wave1_tiny_rover.obs", "base.obs": DATA / "wave1_tiny_base.obs"}
_NUMBER = re.compile(r"-?\d+\.\d+")


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()[:16]


def _assert_same_to_last_digit(got_path: Path, ref_path: Path) -> None:
    got, ref = got_path.read_text().splitlines(), ref_path.read_text().splitlines()
    assert len(got) == len(ref), f"{got_path.name}: {len(got)} lines, wave 1 wrote {len(ref)}"
    n_diff = 0
    for k, (g, r) in enumerate(zip(got, ref)):
        if g == r:
            continue
        n_diff += 1
        assert _NUMBER.sub("#", g) == _NUMBER.sub("#", r), f"{got_path.name} line {k + 1}: {g!r} vs {r!r}"
        for a, b in zip(_NUMBER.findall(g), _NUMBER.findall(r)):
            unit = 10.0 ** -len(b.split(".")[1])
            assert abs(float(a) - float(b)) <= 1.01 * unit, f"{got_path.name} line {k + 1}: {a} vs {b}"
    assert n_diff <= 0.01 * len(ref), f"{got_path.name}: {n_diff} lines differ in the last digit"


def test_reference_rinex_files_are_the_wave1_files() -> None:
    for f, p in RINEX_REFERENCE.items():
        assert _digest(p) == WAVE1_SHA256_16[f]


def test_last_digit_comparison_catches_a_real_change(tmp_path) -> None:
    ref = RINEX_REFERENCE["base.obs"]
    lines = ref.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if re.match(r"G\d\d ", ln))
    one_ulp = lines[:]
    one_ulp[k] = lines[k].replace(lines[k].split()[1], f"{float(lines[k].split()[1]) + 0.001:.3f}", 1)
    (tmp_path / "a.obs").write_text("\n".join(one_ulp) + "\n")
    _assert_same_to_last_digit(tmp_path / "a.obs", ref)
    two_mm = lines[:]
    two_mm[k] = lines[k].replace(lines[k].split()[1], f"{float(lines[k].split()[1]) + 0.003:.3f}", 1)
    (tmp_path / "b.obs").write_text("\n".join(two_mm) + "\n")
    with pytest.raises(AssertionError):
        _assert_same_to_last_digit(tmp_path / "b.obs", ref)
