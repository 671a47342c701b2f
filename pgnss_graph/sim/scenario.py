"""Scenario configuration of the urban-canyon simulator (pydantic models, YAML files).

Every field has a unit in its name; unknown keys are errors (``extra="forbid"``), so a typo in a
scenario file is reported instead of silently ignored. ``load_scenario`` turns validation errors
into one :class:`~pgnss_graph.errors.ConfigError` naming the file and the offending keys.
"""

from __future__ import annotations

import math
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import yaml
from pydantic import (AfterValidator, BaseModel, ConfigDict, Field, ValidationError, field_validator,
                      model_validator)

from ..errors import ConfigError

#: the built-in scenarios and run configurations, shipped with the package
CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"


#: a sensor farther than this from the body origin is a unit mix-up (mm for m), not a vehicle
MAX_LEVER_ARM_M = 10.0


def _lever_arm(v: tuple[float, float, float]) -> tuple[float, float, float]:
    n = math.sqrt(sum(x * x for x in v))
    if not n <= MAX_LEVER_ARM_M:
        raise ValueError(f"a lever arm / translation of {n:g} m is not on a vehicle "
                         f"(at most {MAX_LEVER_ARM_M:g} m from the body origin)")
    return v


def _angles(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if not all(abs(x) <= 360.0 for x in v):
        raise ValueError(f"roll, pitch, yaw must be finite angles within +-360 deg, got {v}")
    return v


#: body-frame offsets (m) and roll/pitch/yaw (deg) of a sensor, checked to be physically plausible
LeverArm = Annotated[tuple[float, float, float], AfterValidator(_lever_arm)]
AnglesDeg = Annotated[tuple[float, float, float], AfterValidator(_angles)]


class _Model(BaseModel):
    # no NaN / infinity anywhere in a configuration (``.nan`` or ``.inf`` in YAML is a typo)
    model_config = ConfigDict(extra="forbid", frozen=False, validate_assignment=True,
                              allow_inf_nan=False)


class Origin(_Model):
    """ENU origin of the scenario (ground level at the start of the street grid)."""

    lat_deg: float = Field(22.2988, ge=-85, le=85)
    lon_deg: float = Field(114.1722, ge=-180, le=180)
    height_m: float = Field(5.0, ge=-500, le=9000)


class CityLayout(str, Enum):
    GRID = "grid"
    GEOJSON = "geojson"
    OPEN = "open"


class City(_Model):
    """The true world the signals and beams meet.

    ``layout``: 'grid' generates a street grid; 'geojson' reads footprints (with ``height_m``) from
    ``footprints_file``; 'open' puts no buildings near the road (open-sky test case).
    """

    layout: CityLayout = CityLayout.GRID
    footprints_file: Optional[Path] = None
    n_blocks_east: int = Field(5, ge=1, le=30)
    n_blocks_north: int = Field(4, ge=1, le=30)
    block_size_m: tuple[float, float] = (70.0, 110.0)
    street_width_m: tuple[float, float] = (15.0, 30.0)
    height_median_m: float = Field(70.0, gt=0)
    height_sigma_log: float = Field(0.55, ge=0)
    height_range_m: tuple[float, float] = (20.0, 200.0)
    buildings_per_block: tuple[int, int] = (2, 5)
    podium_height_m: tuple[float, float] = (12.0, 25.0)
    tower_setback_m: tuple[float, float] = (1.0, 5.0)
    facade_details_per_100m2: float = Field(0.35, ge=0)
    pilaster_spacing_m: tuple[float, float] = (3.0, 8.0)
    band_probability: float = Field(0.7, ge=0, le=1)
    band_max_height_m: float = Field(30.0, gt=0)
    ground_roughness_m: float = Field(0.03, ge=0, description="std of road-surface bumps")
    terrain_max_grade: float = Field(0.08, ge=0, le=0.3, description="steepest slope of the terrain "
                                     "(rise over run; 0: flat, as physics: wave1 sets)")
    terrain_wavelength_m: tuple[float, float] = (500.0, 1500.0)
    ground_grid_m: float = Field(1.0, gt=0)
    trees_per_100m: float = Field(2.0, ge=0)
    street_furniture_per_100m: float = Field(3.0, ge=0)
    parked_cars_per_100m: float = Field(3.0, ge=0)
    parking_min_street_width_m: float = Field(18.0, ge=0)
    open_clearance_m: float = Field(250.0, gt=0, description="'open' layout: nearest building")

    @field_validator("height_range_m", "block_size_m", "street_width_m", "podium_height_m",
                     "tower_setback_m")
    @classmethod
    def _positive_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if v[0] <= 0 or v[1] < v[0]:
            raise ValueError(f"must be a range (low, high) with 0 < low <= high, got {v}")
        return v


class MapErrors(_Model):
    """How the map a user has (``city.geojson``) differs from the true world (OSM-grade)."""

    position_sigma_m: float = Field(1.0, ge=0)
    rotation_sigma_deg: float = Field(1.0, ge=0)
    height_sigma_m: float = Field(3.0, ge=0)
    height_scale_sigma: float = Field(0.05, ge=0)
    merge_probability: float = Field(0.25, ge=0, le=1)
    drop_probability: float = Field(0.03, ge=0, le=1)
    terrain: bool = Field(True, description="the map carries the terrain: each footprint's base at "
                          "the ground under its centroid (plus base_sigma_m); false: every base at "
                          "0 (an OSM-like map with heights above ground only)")
    base_sigma_m: float = Field(0.5, ge=0)


class Vehicle(_Model):
    """The rover: a closed loop through the grid at urban speeds."""

    loop_blocks: tuple[int, int] = (3, 2)
    loop_start_block: tuple[int, int] = (1, 1)
    laps: int = Field(1, ge=1)
    lane_offset_left_m: float = Field(3.0, description="lane centre left of the street centre "
                                      "line (Hong Kong drives on the left)")
    waypoints_enu_m: Optional[list[tuple[float, float]]] = Field(
        None, description="closed loop through these ENU points instead of around grid blocks")
    corner_radius_m: float = Field(7.0, gt=0)
    max_speed_m_s: float = Field(11.0, gt=0, le=40)
    turn_speed_m_s: float = Field(4.5, gt=0)
    accel_m_s2: float = Field(1.5, gt=0)
    decel_m_s2: float = Field(2.0, gt=0)
    stop_probability: float = Field(0.4, ge=0, le=1)
    stop_duration_s: tuple[float, float] = (5.0, 15.0)
    start_wait_s: float = Field(5.0, ge=0, description="static start (filters initialise)")
    duration_s: Optional[float] = Field(None, gt=0, description="stop after this time")
    body_height_m: float = Field(0.5, ge=0)
    pitch_per_accel_deg_per_m_s2: float = Field(0.4, ge=0, description="squat / dive")
    roll_per_lat_accel_deg_per_m_s2: float = Field(0.5, ge=0, description="lean in turns")
    body_oscillation_deg: float = Field(0.3, ge=0, description="road-excited pitch/roll")
    body_oscillation_hz: float = Field(1.3, gt=0)


class Extrinsics(_Model):
    """Sensor placements in the body frame (x forward, y left, z up), metres / degrees."""

    antenna_lever_arm_m: LeverArm = (-0.3, 0.0, 1.45)
    lidar_translation_m: LeverArm = (0.0, 0.0, 1.35)
    lidar_rpy_deg: AnglesDeg = (0.0, 0.0, 0.0)
    imu_translation_m: LeverArm = (0.0, 0.0, 0.0)


class Traffic(_Model):
    """Moving vehicles; double-decker buses occlude walls for the LiDAR and signals for GNSS."""

    n_buses: int = Field(8, ge=0)
    n_cars: int = Field(12, ge=0)
    bus_size_m: tuple[float, float, float] = (11.0, 2.5, 4.4)
    car_size_m: tuple[float, float, float] = (4.5, 1.8, 1.5)
    speed_m_s: tuple[float, float] = (3.0, 9.0)


class ClockModel(_Model):
    bias_s: float = 1.0e-4
    drift_s_s: float = 5.0e-8
    drift_random_walk_s_s_per_sqrt_s: float = 1.0e-10


class SignalModel(str, Enum):
    """How the simulator decides what a receiver tracks.

    ``received_power`` (the default, ``physics: current``): every path (line of sight with
    roof-edge diffraction, single and double facade reflections with Fresnel power, diffuse
    scattering) with its power; a DLL model
    locks on the strongest and sums what lies within a chip (``sim/propagation.py``,
    ``sim/tracking.py``). ``shortest_path`` (``physics: wave1``): the wave-1 rule: a blocked
    signal arrives by its shortest valid single reflection, C/N0 minus a drawn loss.
    """

    RECEIVED_POWER = "received_power"
    SHORTEST_PATH = "shortest_path"


class Gnss(_Model):
    """Signals: constellations, propagation, receiver."""

    start_gps_week: int = Field(2300, ge=1000)
    start_tow_s: float = Field(200000.0, ge=0, lt=604800)
    rate_hz: float = Field(1.0, gt=0, le=20)
    systems: str = "GC"
    elev_mask_deg: float = Field(5.0, ge=0, lt=90)
    cn0_zenith_dbhz: float = Field(47.0, gt=0)
    cn0_horizon_drop_db: float = Field(12.0, ge=0)
    cn0_noise_db: float = Field(1.5, ge=0)
    tracking_threshold_dbhz: float = Field(23.0, ge=0)
    reflection_loss_db: tuple[float, float] = (6.0, 12.0)
    diffuse_share: float = Field(0.35, ge=0, le=1, description="blocked, no specular path: share "
                                 "still tracked through a diffuse path")
    diffuse_loss_db: tuple[float, float] = (10.0, 16.0)
    diffuse_excess_mean_m: float = Field(25.0, gt=0)
    foliage_loss_db: float = Field(6.0, ge=0)
    code_sigma_at_45dbhz_m: float = Field(0.4, gt=0)
    phase_sigma_cyc: float = Field(0.01, ge=0)
    doppler_sigma_hz: float = Field(0.1, ge=0)
    multipath_amplitude: float = Field(0.35, ge=0, le=1)
    multipath_max_m: float = Field(15.0, ge=0)
    iono_scale_error_sigma: float = Field(0.25, ge=0, description="truth = broadcast x (1 + e)")
    tropo_scale_error_sigma: float = Field(0.03, ge=0)
    sisre_sigma_m: float = Field(0.6, ge=0)
    max_reflection_distance_m: float = Field(150.0, gt=0)
    signal_model: SignalModel = SignalModel.RECEIVED_POWER  # physics: wave1 sets shortest_path
    max_double_reflection_distance_m: float = Field(80.0, ge=0, description="walls considered for "
                                                    "two bounces (0: none)")
    facade_materials: tuple[float, float, float] = Field(
        (0.4, 0.45, 0.15), description="shares of buildings clad in glass, concrete, metal")
    antenna_xpd_db: tuple[float, float] = Field((20.0, 3.0), description="antenna cross-polar "
                                                "discrimination at the zenith and the horizon")
    correlator_spacing_chips: float = Field(0.2, gt=0, le=1.0)
    switch_margin_db: float = Field(3.0, ge=0, description="a loop leaves its path for a stronger "
                                    "one only when that is this much stronger")
    acquisition_margin_db: float = Field(3.0, ge=0)
    reacquisition_s: float = Field(1.0, ge=0, description="time above the acquisition level before "
                                   "a lost signal is tracked again")
    scatter_loss_db: tuple[float, float] = Field((14.0, 20.0), description="received_power model: loss "
                                                 "of a diffuse path below a clear LOS (drawn per satellite)")
    rover_clock: ClockModel = ClockModel()
    base_clock: ClockModel = ClockModel(bias_s=-3.0e-4, drift_s_s=-2.0e-8)
    base_offset_enu_m: tuple[float, float, float] = (2500.0, 1800.0, 80.0)
    base_code_sigma_m: float = Field(0.25, gt=0)

    @field_validator("systems")
    @classmethod
    def _systems(cls, v: str) -> str:
        v = v.upper().replace(",", "")
        if not v or set(v) - set("GC"):
            raise ValueError("the simulator makes GPS (G) and BeiDou (C) signals: use e.g. 'GC'")
        return v


class Lidar(_Model):
    """A 32-beam spinning LiDAR (HDL-32E-like)."""

    rate_hz: float = Field(10.0, gt=0, le=40)
    n_beams: int = Field(32, ge=1, le=128)
    vertical_fov_deg: tuple[float, float] = (-30.0, 10.0)
    columns: int = Field(1024, ge=16)
    max_range_m: float = Field(100.0, gt=0)
    min_range_m: float = Field(1.0, ge=0)
    range_sigma_m: float = Field(0.02, ge=0)
    storey_m: float = Field(3.3, gt=0, description="facade window grid: floor height")
    bay_m: float = Field(1.8, gt=0, description="facade window grid: window bay width")
    enabled: bool = True


class ImuGrade(str, Enum):
    CONSUMER = "consumer"
    AUTOMOTIVE = "automotive"
    TACTICAL = "tactical"


class AhrsHeading(str, Enum):
    """Where the AHRS's attitude comes from (``sim/imu.py``, ``sim/ahrs.py``)."""

    GYRO_MAG = "gyro_mag"      # complementary filter: gyro + accelerometer tilt + magnetometer
    GYRO_ONLY = "gyro_only"    # the same without magnetometer: heading drifts with the gyro bias
    NONE = "none"              # roll and pitch only; the published yaw variance says "unknown"
    NEAR_TRUTH = "near_truth"  # the true attitude plus a slow sinusoid (the old simulator)


class Ahrs(_Model):
    """The orientation the IMU message carries: a complementary filter on the simulated samples.

    Roll/pitch are pulled toward the accelerometer's tilt (so they err under acceleration and
    in turns), heading toward a magnetometer whose error is a constant offset (declination,
    installation) plus a disturbance ``floor + near * exp(-d / decay)`` times a unit process
    correlated over ``mag_correlation_m`` of the drive, ``d`` the distance to the nearest wall.
    """

    heading: AhrsHeading = AhrsHeading.GYRO_MAG  # physics: wave1 sets near_truth
    tilt_time_constant_s: float = Field(10.0, gt=0, description="pull toward the gravity direction")
    heading_time_constant_s: float = Field(10.0, gt=0, description="pull toward the magnetometer")
    mag_near_wall_deg: float = Field(8.0, ge=0, description="disturbance amplitude at a wall")
    mag_decay_m: float = Field(10.0, gt=0, description="its decay with the distance to the wall")
    mag_floor_deg: float = Field(0.5, ge=0, description="disturbance amplitude far from walls")
    mag_correlation_m: float = Field(20.0, gt=0, description="along the drive")
    mag_offset_sigma_deg: float = Field(1.0, ge=0, description="constant declination/installation error")
    mag_noise_deg: float = Field(1.0, ge=0, description="white noise of each magnetometer sample")
    initial_heading_sigma_deg: float = Field(3.0, ge=0, description="gyro_only: heading error at the start")


class Imu(_Model):
    rate_hz: float = Field(100.0, gt=0, le=2000)
    grade: ImuGrade = ImuGrade.AUTOMOTIVE
    enabled: bool = True
    ahrs: Ahrs = Ahrs()


class Physics(str, Enum):
    """Option sets of the simulator's physics.

    ``current`` (issue 14): received power (``gnss.signal_model: received_power``), a hilly
    terrain (``city.terrain_max_grade`` 0.08) and an AHRS run on the IMU's own samples
    (``imu.ahrs.heading: gyro_mag``). ``wave1``: the wave-1 simulator byte for byte: flat ground,
    shortest-path reflections, the near-true AHRS. A preset fills in only the keys the file leaves
    out. The default is ``current``; ``wave1`` is kept for comparison (README, "Simulator physics").
    """

    CURRENT = "current"
    WAVE1 = "wave1"


# What each preset sets (section -> key -> value), unless the file sets the key itself.
PHYSICS_PRESETS: dict[str, dict[str, dict[str, object]]] = {
    "wave1": {"gnss": {"signal_model": "shortest_path"}, "city": {"terrain_max_grade": 0.0},
              "imu": {"ahrs": {"heading": "near_truth"}}},
    "current": {"gnss": {"signal_model": "received_power"}, "city": {"terrain_max_grade": 0.08},
                "imu": {"ahrs": {"heading": "gyro_mag"}}},
}


class Scenario(_Model):
    """A complete simulated data set."""

    name: str = "urban_canyon"
    seed: int = 7
    physics: Physics = Physics.CURRENT
    origin: Origin = Origin()
    city: City = City()
    map_errors: MapErrors = MapErrors()
    vehicle: Vehicle = Vehicle()
    extrinsics: Extrinsics = Extrinsics()
    traffic: Traffic = Traffic()
    gnss: Gnss = Gnss()
    lidar: Lidar = Lidar()
    imu: Imu = Imu()

    @model_validator(mode="before")
    @classmethod
    def _physics_preset(cls, data):
        if isinstance(data, dict):
            name = data.get("physics", Physics.CURRENT)
            name = name.value if isinstance(name, Physics) else str(name)
            if name not in PHYSICS_PRESETS:
                return data  # the field's own validation names the bad value
            data = dict(data)
            for section, keys in PHYSICS_PRESETS[name].items():
                sec = data.get(section)
                if isinstance(sec, BaseModel):
                    continue  # a section built in Python is taken as it is (presets are for files)
                sec = dict(sec) if isinstance(sec, dict) else {}
                for k, v in keys.items():
                    if isinstance(v, dict):
                        sub = sec.get(k)
                        if isinstance(sub, BaseModel):
                            continue
                        sub = dict(sub) if isinstance(sub, dict) else {}
                        for kk, vv in v.items():
                            sub.setdefault(kk, vv)
                        sec[k] = sub
                    else:
                        sec.setdefault(k, v)
                data[section] = sec
        return data

    @model_validator(mode="after")
    def _loop_inside_grid(self) -> "Scenario":
        if self.city.layout == CityLayout.GRID:
            bx, by = self.vehicle.loop_start_block
            lx, ly = self.vehicle.loop_blocks
            if bx < 0 or by < 0 or bx + lx > self.city.n_blocks_east or by + ly > self.city.n_blocks_north:
                raise ValueError(
                    f"vehicle.loop_start_block {tuple(self.vehicle.loop_start_block)} + loop_blocks "
                    f"{tuple(self.vehicle.loop_blocks)} leaves the city grid of "
                    f"{self.city.n_blocks_east} x {self.city.n_blocks_north} blocks")
        if self.city.layout == CityLayout.GEOJSON and self.city.footprints_file is None:
            raise ValueError("city.layout 'geojson' needs city.footprints_file")
        if self.city.layout == CityLayout.GEOJSON and not self.vehicle.waypoints_enu_m:
            raise ValueError("city.layout 'geojson' needs vehicle.waypoints_enu_m (the loop)")
        if self.vehicle.waypoints_enu_m is not None and len(self.vehicle.waypoints_enu_m) < 3:
            raise ValueError("vehicle.waypoints_enu_m needs at least 3 points for a closed loop")
        return self


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read a scenario YAML file (None: the built-in urban canyon, ``configs/urban_canyon.yaml``).

    Raises
    ------
    ConfigError
        the file is missing or not YAML, or a key is unknown or has an invalid value.
    """
    p = builtin_or_path(path) if path is not None else CONFIG_DIR / "urban_canyon.yaml"
    sc = load_yaml_model(p, Scenario, "scenario file")
    if sc.city.footprints_file is not None and not sc.city.footprints_file.is_absolute():
        sc.city.footprints_file = (p.parent / sc.city.footprints_file).resolve()
    return sc


def builtin_or_path(path: str | Path) -> Path:
    """``path`` if it exists, else the built-in configuration of that name (``short_test``,
    ``run_heldout_canyon.yaml``), else ``path`` (whose loading then reports it missing)."""
    p = Path(path)
    if p.exists() or p.parent != Path("."):
        return p
    for cand in (CONFIG_DIR / p.name, CONFIG_DIR / f"{p.name}.yaml"):
        if cand.exists():
            return cand
    return p


def load_yaml_model(path: Path, model: type[BaseModel], what: str):
    """Validate a YAML mapping file into ``model``; every problem becomes one ConfigError
    naming the file (missing, not YAML, not a mapping, unknown key, invalid value)."""
    if not path.exists():
        raise ConfigError(f"{path}: {what} not found")
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a {what} (YAML)")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file, expected a {what} (YAML)") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {what} ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(_yaml_error_line(path, exc)) from None
    if data is None:  # empty or only comments: never silently run the defaults
        raise ConfigError(f"{path}: the {what} is empty (write {{}} to take every default)")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a {what} must be a mapping of sections")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{path}: " + format_validation_error(exc)) from None


def _yaml_error_line(path: Path, exc: yaml.YAMLError) -> str:
    """A YAML syntax error as one line: 'file:line: not valid YAML: problem (context)'."""
    mark = getattr(exc, "problem_mark", None)
    where = f"{path}:{mark.line + 1}" if mark is not None else f"{path}"
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    context = getattr(exc, "context", None)
    return f"{where}: not valid YAML: {problem}" + (f" ({context})" if context else "")


def format_validation_error(exc: ValidationError) -> str:
    """One line per problem: 'section.key: message'."""
    parts = []
    for err in exc.errors():
        loc = ".".join(str(x) for x in err["loc"]) or "(top level)"
        msg = "unknown key" if err["type"] == "extra_forbidden" else err["msg"]
        msg = msg.removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}")
    return "; ".join(parts)


def scenario_to_yaml(sc: Scenario) -> str:
    """The resolved scenario as YAML (every default written out)."""
    return yaml.safe_dump(sc.model_dump(mode="json"), sort_keys=False)
