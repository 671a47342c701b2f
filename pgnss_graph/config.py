"""Run configuration of ``pgnss run`` (pydantic models, YAML files, unknown keys rejected).

A run names a dataset (the built-in simulator scenario, or RINEX files with optional base and
ground truth), the methods to run, and the settings of each estimator. Relative paths in a file
are resolved against the file's folder. ``RunConfig.resolved()`` is what the run folder keeps.
"""

from __future__ import annotations

from datetime import datetime, timezone
from enum import Enum
from pathlib import Path
from typing import Optional

from pydantic import BaseModel, ConfigDict, Field, field_validator

from .errors import ConfigError
from .citymodel.calibration import MatchCovarianceModel
from .citymodel.scan_matching import MatchSettings
from .estimators.settings import GraphSettings, PseudorangeMode, RobustSettings
from .estimators.ukf import UkfSettings
from .factors.imu import ImuNoise
from .factors.robust import Kernel
from .lidar.features import FeatureSettings
from .lidar.odometry import OdometrySettings
from .methods import Method
from .navigation.odometry_gate import OdometryGateSettings
from .perception.cn0_model import Cn0Prior
from .frames import HEIGHT_RANGE_M, ecef_to_geodetic, geodetic_problem
from .sim.scenario import CONFIG_DIR, AnglesDeg, LeverArm, builtin_or_path, load_yaml_model


class DatasetKind(str, Enum):
    SIMULATED = "simulated"
    RINEX = "rinex"


class _Model(BaseModel):
    # no NaN / infinity anywhere in a configuration (``.nan`` or ``.inf`` in YAML is a typo)
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Extrinsic(_Model):
    """A sensor pose in the body frame: translation (m) and roll, pitch, yaw (deg, ZYX)."""

    translation_m: LeverArm = (0.0, 0.0, 0.0)
    rotation_rpy_deg: AnglesDeg = (0.0, 0.0, 0.0)

    def rotation_matrix(self):
        from scipy.spatial.transform import Rotation

        r, p, y = self.rotation_rpy_deg
        return Rotation.from_euler("ZYX", [y, p, r], degrees=True).as_matrix()


class Dataset(_Model):
    """Where the measurements come from.

    ``simulated``: ``scenario`` (default: the built-in urban canyon) is simulated once and cached.
    ``rinex``: rover observations and navigation files, optional base and ground truth.
    """

    kind: DatasetKind = DatasetKind.SIMULATED
    name: Optional[str] = None
    scenario: Optional[Path] = None
    rover_obs: Optional[Path] = None
    nav: list[Path] = Field(default_factory=list)
    base_obs: Optional[Path] = None
    base_pos_ecef_m: Optional[tuple[float, float, float]] = None
    truth: Optional[str] = Field(None, description="file, or 'lat,lon,h' of a static point")
    truth_label: str = "ground truth"
    systems: str = "GC"
    lever_arm_m: LeverArm = (0.0, 0.0, 0.0)
    lidar: Optional[Path] = Field(None, description="ROS1/ROS2 bag, KITTI .bin folder or PCD files")
    lidar_rate_hz: float = Field(10.0, gt=0, description="frame rate of files without time stamps")
    lidar_times: Optional[Path] = Field(None, description="KITTI/PCD folders: a file of frame stamps, one "
                                        "per line (UTC Unix seconds, or seconds from lidar_start_utc)")
    lidar_start_utc: Optional[datetime] = Field(None, description="KITTI/PCD folders: UTC time of the "
                                                "first frame (ISO 8601, e.g. 2021-05-17T02:31:00.5Z)")
    T_body_lidar: Optional[Extrinsic] = None
    T_body_imu: Optional[Extrinsic] = Field(None, description="IMU pose in the body (default: aligned)")
    city_model: Optional[Path] = Field(None, description="GeoJSON footprints, an OSM extract (.osm.pbf), "
                                       "KML/KMZ extruded buildings or CityGML (.gml)")
    city_default_height_m: float = Field(10.0, gt=0, description="OSM buildings without a height")
    city_ground_height_m: Optional[float] = Field(None, ge=-500, le=9000, description="KML: WGS-84 "
                                                  "ellipsoidal height of the ground the buildings stand on")
    city_geoid_undulation_m: float = Field(0.0, ge=-120, le=90, description="CityGML: N (ellipsoid minus "
                                           "geoid) added to the file's heights (Berlin DHHN2016: about 39.5)")
    enu_origin: Optional[tuple[float, float, float]] = Field(
        None, description="lat_deg, lon_deg, h_m of the local frame (default: the rover's approximate position)")

    @field_validator("lidar_start_utc")
    @classmethod
    def _utc(cls, v):
        if v is not None and v.tzinfo is None:
            v = v.replace(tzinfo=timezone.utc)  # a time without a zone is UTC, as ROS stamps are
        return v

    @field_validator("enu_origin")
    @classmethod
    def _on_the_ground(cls, v):
        why = None if v is None else geodetic_problem(*v)
        if why:
            raise ValueError(f"(lat_deg, lon_deg, h_m): {why}")
        return v

    @field_validator("base_pos_ecef_m")
    @classmethod
    def _ecef_on_the_ground(cls, v):
        if v is not None:
            h = float(ecef_to_geodetic(v)[2])
            lo, hi = HEIGHT_RANGE_M
            if not lo <= h <= hi:
                raise ValueError(f"ECEF position {v} is {h:.0f} m from the ellipsoid (outside "
                                 f"{lo:g}..{hi:g} m): not a base station")
        return v

    @field_validator("systems")
    @classmethod
    def _systems(cls, v: str) -> str:
        letters = "".join(ch for ch in v.upper() if ch.isalpha())
        if not letters or set(letters) - set("GECJ"):
            raise ValueError(f"systems must use G, E, C, J (got {v!r})")
        return letters


class SnapshotSettings(_Model):
    elev_mask_deg: float = Field(15.0, ge=0, lt=90)
    cn0_mask_dbhz: float = Field(0.0, ge=0)
    sigma0_m: float = Field(3.0, gt=0)


class PerceptionSettings(_Model):
    """Perceived-environment NLOS detection and correction (needs a LiDAR bag).

    ``enabled``: None runs it whenever the dataset has LiDAR. Heights come from the dataset's city
    model when ``use_city_model`` (else ``default_height_m``). Geometric NLOS flags are confirmed
    by a C/N0 ``cn0_deficit_db`` below the receiver's LOS level (None: geometry only).
    ``wls_nc_restore``: in an epoch the exclusions leave with too few satellites, ``wls_nc`` brings
    back the strongest excluded signals, down-weighted, instead of losing the epoch (availability
    up, mean error up a little: on the built-in canyon 89.6 % -> 92.3 % against wls's 93.0 %, and
    14.1 m -> 14.6 m). False gives the paper's pure exclusion.
    ``city_model_nlos``: the city model completes the LiDAR where it sees no wall (model-blocked
    signals are NLOS candidates, still confirmed by C/N0; NLOS signals without a LiDAR reflector
    take the model's shortest reflection with both legs free). On the built-in canyon precision
    0.947 -> 0.933, recall 0.741 -> 0.947, wls_nc 14.6 -> 11.0 m. False: the LiDAR alone (Wen et al.).
    ``check_corrections``: a correction is applied only where the measurement shows it
    (``navigation.nlos.contradicted_corrections``: at the prediction, the signal's residual lies
    nearer the predicted excess than zero, or the test cannot tell them apart); one it
    contradicts is not applied and the signal keeps the correction's variance. False: the
    correction as the reflection model gives it (Wen et al.).
    ``check_sigmas``: the excess must be this many residual standard deviations (the prediction's
    horizontal sigma and 1 m of code noise) from zero for the test to decide.
    ``unmapped_wall_height``: the height of a wall whose top the LiDAR did not see and which no
    footprint edge of the city model explains, where the model covers the place (a footprint
    edge within 50 m): 'observed', its observed top (a lower bound: the map says no building
    stands there, so it is a tree crown, a vehicle, a hoarding, or a building the map lacks);
    'default', ``default_height_m`` (the height of a building the LiDAR cannot see the top of).
    Without a city model every such wall takes the default.
    """

    enabled: Optional[bool] = None
    lidar_topic: str = "/lidar/points"
    imu_topic: Optional[str] = "/imu/data"
    default_height_m: float = Field(40.0, gt=0)
    use_city_model: bool = True
    unmapped_wall_height: str = Field("observed", pattern="^(observed|default)$")
    cn0_deficit_db: Optional[float] = Field(3.0, ge=0)
    margin_deg: float = 0.0
    no_reflector: str = Field("exclude", pattern="^(exclude|downweight)$")
    correction_sigma_m: float = Field(4.0, gt=0)
    check_corrections: bool = True
    check_sigmas: float = Field(2.0, ge=0)
    wls_nc_restore: bool = True
    city_model_nlos: bool = True
    skyplots: int = Field(3, ge=0, le=20)
    cn0_prior: Cn0Prior = Field(Cn0Prior(), description="the receiver's LOS C/N0 before any data (the "
                                "envelope is learnt online from it): set your receiver's curve and weight")


class CityNlos(str, Enum):
    NONE = "none"
    UNCORRECTED = "uncorrected"
    ALL = "all"


class FusionSettings(_Model):
    """LiDAR odometry + city-model priors + ray-cast NLOS elimination (``fusion_*`` methods).

    ``enabled``: None runs fusion whenever the dataset has LiDAR and a city model.
    ``pseudorange_mode``: None uses double differences when there is a base station, else the
    (LiDAR-corrected) undifferenced pseudoranges. ``city_model_nlos``: which signals the model
    hides from the current antenna estimate are dropped ('uncorrected': those the LiDAR
    perception did not correct). ``batch_passes``: rounds of ``fusion_batch`` that re-decide NLOS and
    re-match the city model at the smoothed poses before solving again (0: one solve on the online
    navigator's decisions and matches). Chosen on the calibration canyon: 0 / 1 / 2 rounds give
    0.778 / 0.775 / 0.757 m in 1 / 30 / 61 s, a gain not worth a minute of the main job.
    ``covariance``: the calibrated city-model match covariance (``pgnss calibrate`` fits it).
    ``odometry_gate``: the consistency test of each odometry interval against the GNSS
    (``navigation.odometry_gate``), in the factor graph and the UKF alike.
    """

    enabled: Optional[bool] = None
    lidar_topic: str = "/lidar/points"
    pseudorange_mode: Optional[PseudorangeMode] = None
    city_model_nlos: CityNlos = CityNlos.ALL
    use_city_model_priors: bool = True
    # the LiDAR walls (Wen et al.) add nothing where the city model already drops what it blocks:
    # on the calibration canyon fusion_fixed_lag 0.883 / 0.886 m zero-delay with / without them,
    # 0.744 / 0.747 m smoothed, and without them each epoch saves the wall detection (~55 ms)
    lidar_nlos: bool = Field(False, description="LiDAR walls decide NLOS in the fusion too")
    batch_passes: int = Field(0, ge=0, le=20)
    # opt-in: on the built-in canyon fusion_batch 0.75 -> 0.63 m, fusion_fixed_lag 0.79 -> 0.61 m
    imu: bool = Field(False, description="preintegrated IMU (the bag's imu topic) between epochs "
                      "instead of the constant-velocity model")
    imu_noise: ImuNoise = ImuNoise()
    prior_robust: RobustSettings = RobustSettings(kernel=Kernel.HUBER, k=1.345)
    odometry: OdometrySettings = OdometrySettings()
    odometry_gate: OdometryGateSettings = OdometryGateSettings()
    matching: MatchSettings = MatchSettings()
    features: FeatureSettings = FeatureSettings()
    covariance: MatchCovarianceModel = MatchCovarianceModel()
    plots_every: int = Field(5, ge=1, description="covariance ellipse every n-th prior in the plot")


class CityGnssSettings(_Model):
    """City-model-aided GNSS without LiDAR: ``wls_city``, ``fgo_city_fixed_lag``, ``fgo_city_batch``.

    At each epoch the city model is ray cast from the *predicted* antenna and from candidates
    around it (rings at one and two sigma of the prediction; shadow matching at a start-up); a
    signal is *model-blocked* where the weighted share of blocked candidates reaches
    ``robust_share``. ``exclude``: which model-blocked signals are dropped ('all'; 'uncorrected'
    with ``reflection_correction``: those without the model's reflection correction; 'none').
    A drop needs the signal's C/N0 to confirm it: a deficit below the LOS envelope more than
    ``cn0_margin_db`` beyond the median deficit of the model-clear signals so far (None: no
    confirmation); an unconfirmed model-blocked signal is kept as it is (or, with
    ``unconfirmed_sigma_m``, with that much more noise: on the 2019 drive the model blocked strong,
    plainly line-of-sight signals even from the true position, and down-weighting them by 5 m
    doubled the graph's error there). Floors: at least ``min_kept`` signals and an HDOP within ``max_hdop`` at the
    prediction, the least-blocked dropped signals coming back with ``restored_sigma_m`` more
    noise. ``oracle``: where the data set has a truth, each city method is also run with the
    decisions taken at the true position (``<method>_oracle``, evaluation only).

    Defaults chosen on hk-tst-20210517's M8T (the calibration drive), inside the model's
    coverage; two rules came from the other drives' failures (the plain C/N0-only rule kept on the
    signals the model does not block: the F9P; unconfirmed signals not down-weighted: 2019). On
    the M8T the model's reflection corrections made ``fgo_city_batch`` worse (4.63 m against
    3.50 m with exclusion), exclusion without C/N0 confirmation left ``wls_city`` at 0.99 x
    ``wls``; with it and these defaults 0.89 x.
    """

    exclude: CityNlos = CityNlos.ALL
    reflection_correction: bool = False
    robust_share: float = Field(0.8, gt=0.5, le=1.0)
    cn0_margin_db: Optional[float] = 6.0
    unconfirmed_sigma_m: Optional[float] = Field(None, ge=0)
    min_kept: int = Field(8, ge=0)
    max_hdop: Optional[float] = Field(3.0, gt=0)
    restored_sigma_m: float = Field(10.0, ge=0)
    oracle: bool = True


class NavigatorOptions(_Model):
    """How the online navigators start and search (``navigation.settings.NavigatorSettings``).

    ``init_sigma_h_m``: horizontal uncertainty of the first snapshot fix (urban fixes are tens of
    metres off: the NLOS decisions then use shadow matching over that uncertainty); ``search_m`` /
    ``max_search_m``: the city-model search radius when no match was accepted for ``lost_after``
    epochs (2.5 sigma of the prediction between the two); ``ahrs_attitude``: the IMU message's
    orientation as the attitude walls are placed with; ``covariance``: the zero-delay output
    carries the antenna covariance (an iSAM2 marginal, about 1 ms); ``bridge_gaps``: through a
    GNSS outage, a predicted state every GNSS interval (status ``predicted``);
    ``search_min_redundancy``: the graph navigator searches the city model only at an epoch whose
    signals, after the NLOS decisions, have at least this many measurements beyond the unknowns
    (3 + one clock per constellation). Its prediction's sigma is the graph's marginal, scaled by
    the epoch's residuals (``Navigator._effective_sigma``); without a redundant measurement there
    are no residuals and nothing checks it: seed 25 of the seed sweep's short drive searched from
    four satellites 23 m off, stating 8.8 m, and locked on an alignment 17.6 m off for the whole
    drive. 2 was tried and refused the searches the deep canyons need (``family_supertall``'s
    epochs have one redundant signal: its lock came 20 s later, ``fusion_batch`` 0.77 -> 1.51 m).
    ``search_consistency_probability``: also the chi-square test of that epoch's signals at their
    own fix (``gnss.consistency``, as the UKF's start; None: not tested; 0.99 did as 2 did).
    ``hold_until_match_s``: until its first accepted city-model match, a fusion navigator's
    fixed-lag window reaches back to its first state (at most this long, s; 0: off), so the
    match reaches the start through the odometry before those states leave; the fixed-lag
    smoothed estimates of those states come that much later, the zero-delay output barely
    changes. Found on ``family_supertall`` (a test city: its first match at 27 s, its first
    seven states 37-60 m off when they left a 20 s window with the GNSS alone), chosen on the
    calibration canyons: ``fusion_fixed_lag`` 0.56 -> 0.56 m (first match at 14 s) and 0.64 ->
    0.52 m (26 s), ``fusion_batch`` 0.55 -> 0.55 and 0.52 -> 0.49 m, zero-delay unchanged,
    latency p95 not longer.
    """

    init_sigma_h_m: float = Field(20.0, gt=0)
    search_m: float = Field(12.0, ge=0)
    max_search_m: float = Field(24.0, ge=0)
    lost_after: int = Field(5, ge=1)
    search_min_redundancy: int = Field(1, ge=0)
    search_consistency_probability: Optional[float] = Field(None, gt=0, lt=1)
    hold_until_match_s: float = Field(60.0, ge=0)
    ahrs_attitude: bool = True
    covariance: bool = True
    bridge_gaps: bool = True


class RunConfig(_Model):
    name: Optional[str] = None
    dataset: Dataset = Dataset()
    methods: list[Method] = Field(default_factory=lambda: list(Method))
    snapshot: SnapshotSettings = SnapshotSettings()
    graph: GraphSettings = GraphSettings()
    perception: PerceptionSettings = PerceptionSettings()
    fusion: FusionSettings = FusionSettings()
    ukf: UkfSettings = UkfSettings()
    navigator: NavigatorOptions = NavigatorOptions()
    city: CityGnssSettings = CityGnssSettings()
    plots: bool = True

    @property
    def run_name(self) -> str:
        if self.name:
            return self.name
        if self.dataset.name:
            return self.dataset.name
        if self.dataset.kind == DatasetKind.SIMULATED:
            return (self.dataset.scenario.stem if self.dataset.scenario else "urban_canyon")
        return self.dataset.rover_obs.stem if self.dataset.rover_obs else "run"

    def resolved(self) -> dict:
        return self.model_dump(mode="json")


def load_run_config(path: str | Path | None) -> RunConfig:
    """Read a run configuration (None: the built-in urban-canyon run).

    Raises
    ------
    ConfigError
        missing file, invalid YAML, unknown key, invalid value, or a referenced file that is
        missing.
    """
    if path is None:
        cfg = RunConfig()
        cfg.dataset.scenario = CONFIG_DIR / "urban_canyon.yaml"
        return cfg
    p = builtin_or_path(path)
    cfg = load_yaml_model(p, RunConfig, "run configuration")
    base = p.resolve().parent
    ds = cfg.dataset

    def res(q: Path | None) -> Path | None:
        return None if q is None else (q if q.is_absolute() else (base / q).resolve())

    ds.scenario = res(ds.scenario)
    if ds.scenario is not None and not ds.scenario.exists() and builtin_or_path(ds.scenario.name).exists():
        ds.scenario = builtin_or_path(ds.scenario.name)  # a built-in scenario named from a user's file
    ds.rover_obs = res(ds.rover_obs)
    ds.nav = [res(n) for n in ds.nav]
    ds.base_obs = res(ds.base_obs)
    ds.lidar = res(ds.lidar)
    ds.city_model = res(ds.city_model)
    if ds.truth and not _looks_like_point(ds.truth):
        ds.truth = str(res(Path(ds.truth)))
    elif ds.truth:
        from .errors import InputFileError
        from .evaluation.trajectory_io import static_point

        try:
            static_point(ds.truth)
        except InputFileError as exc:
            raise ConfigError(f"{p}: dataset.truth: {exc.message}") from None
    if ds.kind == DatasetKind.SIMULATED and ds.scenario is None:
        ds.scenario = CONFIG_DIR / "urban_canyon.yaml"
    if ds.kind == DatasetKind.RINEX:
        if ds.rover_obs is None or not ds.nav:
            raise ConfigError(f"{p}: a 'rinex' dataset needs dataset.rover_obs and dataset.nav")
        for q in ([ds.rover_obs, *ds.nav] + [x for x in (ds.base_obs, ds.lidar, ds.city_model) if x]):
            if not q.exists():
                raise ConfigError(f"{p}: dataset file not found: {q}")
    if Method.DGNSS in cfg.methods and ds.kind == DatasetKind.RINEX and ds.base_obs is None:
        raise ConfigError(f"{p}: method dgnss needs dataset.base_obs")
    return cfg


def _looks_like_point(text: str) -> bool:
    parts = [x for x in text.replace(",", " ").split() if x]
    try:
        return len(parts) == 3 and all(float(x) or True for x in parts)
    except ValueError:
        return False
