"""The estimation methods a run can name, one enum for every layer (DESIGN section 12).

The snapshot solvers (``gnss.spp``) take the first three; a run configuration lists any of them.
"""

from __future__ import annotations

from enum import Enum


class Method(str, Enum):
    LS = "ls"
    WLS = "wls"
    WLS_NC = "wls_nc"
    DGNSS = "dgnss"
    FGO_BATCH = "fgo_batch"
    FGO_FIXED_LAG = "fgo_fixed_lag"
    FUSION_BATCH = "fusion_batch"
    FUSION_FIXED_LAG = "fusion_fixed_lag"
    UKF = "ukf"
    WLS_CITY = "wls_city"
    FGO_CITY_BATCH = "fgo_city_batch"
    FGO_CITY_FIXED_LAG = "fgo_city_fixed_lag"


SNAPSHOT_METHODS = (Method.LS, Method.WLS, Method.DGNSS)
#: city-model-aided GNSS without LiDAR (issue 13): the model's ray-cast decisions at the prediction
CITY_METHODS = (Method.WLS_CITY, Method.FGO_CITY_BATCH, Method.FGO_CITY_FIXED_LAG)

__all__ = ["Method", "SNAPSHOT_METHODS", "CITY_METHODS"]
