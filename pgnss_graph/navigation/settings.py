"""What a navigator uses and how: one settings object, built from a run configuration's blocks.

The same :class:`~pgnss_graph.navigation.navigator.Navigator` is every online method; only the
sensors differ:

=====================  ==========  ===========  ===============  ==================
method                 LiDAR NLOS  odometry     city-model prior  drop model-blocked
=====================  ==========  ===========  ===============  ==================
``fgo_fixed_lag``      yes*        no           no               no
``fusion_fixed_lag``   yes*        yes          yes              ``fusion.city_model_nlos``
=====================  ==========  ===========  ===============  ==================

(*) where the data set has a LiDAR and ``perception`` is not disabled. The UKF
(:mod:`pgnss_graph.navigation.ukf`) takes the fusion's front end.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from ..config import CityNlos, FusionSettings, PerceptionSettings
from ..estimators.settings import GraphSettings
from ..perception.cn0_model import Cn0Prior, OnlineCn0Envelope
from ..perception.nlos import NlosConfig, NoReflector
from .nlos import NlosSettings


class Cn0PriorSettings(BaseModel):
    """The LOS C/N0 curve assumed before any data (``perception.cn0_model.Cn0Prior``): set your
    receiver's curve and a larger weight when you know it."""

    model_config = ConfigDict(extra="forbid")
    el_deg: tuple[float, ...] = Cn0Prior().el_deg
    cn0_dbhz: tuple[float, ...] = Cn0Prior().cn0_dbhz
    weight: float = Field(Cn0Prior().weight, ge=0, description="signals per elevation bin the prior is worth")


class NavigatorSettings(BaseModel):
    """Everything a navigator is configured with.

    ``lidar_nlos``: LiDAR walls decide NLOS (needs a LiDAR); ``odometry``: LiDAR odometry factors
    between epochs; ``city_model_priors``: scan-to-model position priors; ``drop_model_blocked``:
    remove signals the city model blocks; ``imu``: preintegrated IMU between epochs instead of
    the constant-velocity model; ``ahrs_attitude``: the IMU message's orientation as the attitude
    the perception projects walls with; ``covariance``: the zero-delay output carries the
    antenna covariance (an iSAM2 marginal, ~1 ms).
    """

    model_config = ConfigDict(extra="forbid")
    graph: GraphSettings = GraphSettings()
    perception: PerceptionSettings = PerceptionSettings()
    fusion: FusionSettings = FusionSettings()
    lidar_nlos: bool = True
    odometry: bool = False
    city_model_priors: bool = False
    drop_model_blocked: CityNlos = CityNlos.NONE
    imu: bool = False
    ahrs_attitude: bool = True
    covariance: bool = True
    search_m: float = Field(12.0, ge=0, description="city-model search radius when lost (at least)")
    max_search_m: float = Field(24.0, ge=0, description="... and at most (2.5 sigma of the prediction between)")
    init_sigma_h_m: float = Field(20.0, gt=0, description="horizontal sigma of the first fix (urban "
                                  "snapshot fixes are tens of metres off)")
    lost_after: int = Field(5, ge=1, description="epochs without an accepted prior before searching")
    cn0_prior: Cn0PriorSettings = Cn0PriorSettings()

    @classmethod
    def gnss(cls, graph: GraphSettings | None = None, perception: PerceptionSettings | None = None,
             **kw) -> "NavigatorSettings":
        """GNSS factors only (with LiDAR NLOS decisions where there is a LiDAR): ``fgo_fixed_lag``."""
        return cls(graph=graph or GraphSettings(), perception=perception or PerceptionSettings(), **kw)

    @classmethod
    def fusion_of(cls, graph: GraphSettings | None = None, perception: PerceptionSettings | None = None,
                  fusion: FusionSettings | None = None, **kw) -> "NavigatorSettings":
        """GNSS + LiDAR odometry + city-model priors + ray-cast NLOS: ``fusion_fixed_lag``."""
        f = fusion or FusionSettings()
        return cls(graph=graph or GraphSettings(), perception=perception or PerceptionSettings(), fusion=f,
                   odometry=True, city_model_priors=f.use_city_model_priors,
                   drop_model_blocked=f.city_model_nlos, imu=f.imu, **kw)

    def nlos_settings(self) -> NlosSettings:
        p = self.perception
        return NlosSettings(
            lidar=self.lidar_nlos and p.enabled is not False,
            complete_with_city_model=p.city_model_nlos and p.use_city_model,
            use_city_model_heights=p.use_city_model, drop_model_blocked=self.drop_model_blocked.value,
            cn0_deficit_db=p.cn0_deficit_db, default_height_m=p.default_height_m,
            nlos=NlosConfig(margin_deg=p.margin_deg, no_reflector=NoReflector(p.no_reflector),
                            correction_sigma_m=p.correction_sigma_m))

    def envelope(self) -> OnlineCn0Envelope:
        c = self.cn0_prior
        return OnlineCn0Envelope(Cn0Prior(tuple(c.el_deg), tuple(c.cn0_dbhz), c.weight))


__all__ = ["NavigatorSettings", "Cn0PriorSettings"]
