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

#: the trajectories a run of each method writes beyond the method's own name: an online
#: navigator's zero-delay output, the UKF's offline smoothing, the batch on the uncorrected
#: pseudoranges, the city methods' oracle (evaluation only, with a truth)
_EXTRA = {Method.FGO_BATCH: ("fgo_batch_raw",), Method.FGO_FIXED_LAG: ("fgo_fixed_lag_filter",),
          Method.FUSION_FIXED_LAG: ("fusion_fixed_lag_filter",), Method.UKF: ("ukf_smoothed",),
          Method.WLS_CITY: ("wls_city_oracle",), Method.FGO_CITY_BATCH: ("fgo_city_batch_oracle",),
          Method.FGO_CITY_FIXED_LAG: ("fgo_city_fixed_lag_filter", "fgo_city_fixed_lag_oracle")}


#: the corrected-epoch table's evaluation-only snapshot oracles of a run with ``wls_nc`` and a
#: simulator's per-signal truth (``metrics.json`` ``nlos_epochs`` keys, not trajectories)
NLOS_ORACLES = ("wls_exclude_true_nlos_oracle", "wls_nc_true_excess_oracle")


def trajectories_of(method: Method | str) -> tuple[str, ...]:
    """Names of the trajectories a run of ``method`` can write (``metrics.json`` keys)."""
    m = Method(method)
    return (m.value, *_EXTRA.get(m, ()))


__all__ = ["Method", "SNAPSHOT_METHODS", "CITY_METHODS", "NLOS_ORACLES", "trajectories_of"]
