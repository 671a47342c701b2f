"""What a navigator uses and how: one settings object, built from a run configuration's blocks.

The same :class:`~pgnss_graph.navigation.navigator.Navigator` is every online method; only the
sensors differ:

======================  ==========  ===========  ===============  ==================
method                  LiDAR NLOS  odometry     city-model prior  drop model-blocked
======================  ==========  ===========  ===============  ==================
``fgo_fixed_lag``       yes*        no           no               no
``fgo_city_fixed_lag``  no          no           no               ``city.exclude``
``fusion_fixed_lag``    yes*        yes          yes              ``fusion.city_model_nlos``
======================  ==========  ===========  ===============  ==================

(*) where the data set has a LiDAR and ``perception`` is not disabled; ``fgo_fixed_lag``
uses the city model only to complete its LiDAR (without LiDAR it is GNSS alone). The UKF
(:mod:`pgnss_graph.navigation.ukf`) takes the fusion's front end.
"""

from __future__ import annotations

from ..config import CityGnssSettings, CityNlos, FusionSettings, NavigatorOptions, PerceptionSettings
from ..estimators.settings import GraphSettings
from ..perception.cn0_model import OnlineCn0Envelope
from ..perception.nlos import NlosConfig, NoReflector
from .nlos import NlosSettings


class NavigatorSettings(NavigatorOptions):
    """Everything a navigator is configured with: the run configuration's ``navigator`` options
    (start-up, search; inherited), its ``graph``, ``perception`` and ``fusion`` blocks, and which
    sensors this navigator uses: ``lidar_nlos`` (LiDAR walls decide NLOS; needs a LiDAR),
    ``odometry`` (LiDAR odometry factors between epochs), ``city_model_priors`` (scan-to-model
    position priors), ``drop_model_blocked`` (remove signals the city model blocks), ``imu``
    (preintegrated IMU between epochs instead of the constant-velocity model).
    """

    graph: GraphSettings = GraphSettings()
    perception: PerceptionSettings = PerceptionSettings()
    fusion: FusionSettings = FusionSettings()
    lidar_nlos: bool = True
    odometry: bool = False
    city_model_priors: bool = False
    drop_model_blocked: CityNlos = CityNlos.NONE
    imu: bool = False
    city_model_nlos: bool = True
    city: CityGnssSettings | None = None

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
                   odometry=True, city_model_priors=f.use_city_model_priors, lidar_nlos=f.lidar_nlos,
                   drop_model_blocked=f.city_model_nlos, imu=f.imu, **kw)

    @classmethod
    def city_of(cls, graph: GraphSettings | None = None, perception: PerceptionSettings | None = None,
                city: CityGnssSettings | None = None, **kw) -> "NavigatorSettings":
        """GNSS factors with the city model's ray-cast decisions, no LiDAR: ``fgo_city_fixed_lag``."""
        c = city or CityGnssSettings()
        return cls(graph=graph or GraphSettings(), perception=perception or PerceptionSettings(), city=c,
                   lidar_nlos=False, drop_model_blocked=c.exclude, **kw)

    def nlos_settings(self) -> NlosSettings:
        p = self.perception
        c = self.city
        nlos = NlosConfig(margin_deg=p.margin_deg, no_reflector=NoReflector(p.no_reflector),
                          correction_sigma_m=p.correction_sigma_m)
        if c is not None:
            return NlosSettings(
                lidar=False, city_model=self.city_model_nlos,
                complete_with_city_model=c.reflection_correction, use_city_model_heights=True,
                drop_model_blocked=c.exclude.value, cn0_deficit_db=p.cn0_deficit_db, robust_share=c.robust_share,
                min_kept=c.min_kept, max_hdop=c.max_hdop, restored_sigma_m=c.restored_sigma_m,
                drop_cn0_margin_db=c.cn0_margin_db, unconfirmed_sigma_m=c.unconfirmed_sigma_m,
                cn0_only_where_clear=True, nlos=nlos, check_corrections=p.check_corrections,
                check_sigmas=p.check_sigmas)
        return NlosSettings(
            city_model=self.city_model_nlos,
            lidar=self.lidar_nlos and p.enabled is not False,
            complete_with_city_model=p.city_model_nlos and p.use_city_model,
            use_city_model_heights=p.use_city_model, drop_model_blocked=self.drop_model_blocked.value,
            cn0_deficit_db=p.cn0_deficit_db, default_height_m=p.default_height_m, nlos=nlos,
            unmapped_observed=p.unmapped_wall_height == "observed", check_corrections=p.check_corrections,
            check_sigmas=p.check_sigmas)

    def envelope(self) -> OnlineCn0Envelope:
        return OnlineCn0Envelope(self.perception.cn0_prior)


__all__ = ["NavigatorSettings"]
