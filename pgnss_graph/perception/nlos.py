"""NLOS detection and correction from perceived walls (Wen et al. steps II-III, DESIGN 4).

A satellite below a top edge (``skyplot``) is NLOS. Its reflector is a detected wall *facing the
satellite* (s . n > 0, usually the building across the street from the blocking one) with a
valid mirror-image reflection point on it (``citymodel.reflection``); the excess path is
2 alpha cos(el) cos(daz) and the corrected pseudorange pr - excess gets an inflated variance.
NLOS satellites with no detected reflector are excluded or down-weighted, per configuration.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from pydantic import BaseModel, ConfigDict

from ..citymodel.mesh import Walls
from ..citymodel.reflection import specular_reflections
from .skyplot import TopEdges, nlos_flags, top_edges

LOS, CORRECTED, EXCLUDED, DOWNWEIGHTED = "los", "corrected", "excluded", "downweighted"


class NoReflector(str, Enum):
    EXCLUDE = "exclude"
    DOWNWEIGHT = "downweight"


class NlosConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    margin_deg: float = 0.0
    no_reflector: NoReflector = NoReflector.EXCLUDE
    downweight_sigma_m: float = 30.0
    correction_sigma_m: float = 4.0
    max_reflection_distance_m: float = 120.0


@dataclass
class NlosDecision:
    """Per satellite of one epoch.

    nlos : (n,) below a top edge;  action : (n,) 'los', 'corrected', 'excluded', 'downweighted'
    excess_m : (n,) correction subtracted from the pseudorange (0 unless corrected)
    extra_var_m2 : (n,) variance added to the pseudorange's (inf: excluded)
    edges : the top edges the decision used
    """

    nlos: np.ndarray
    action: np.ndarray
    excess_m: np.ndarray
    extra_var_m2: np.ndarray
    edges: TopEdges


def decide(walls: Walls, antenna_enu_m: np.ndarray, sat_dir_enu: np.ndarray, sat_az_rad: np.ndarray,
           sat_el_rad: np.ndarray, cfg: NlosConfig) -> NlosDecision:
    """NLOS flags and corrections for satellites seen from ``antenna_enu_m``.

    ``sat_dir_enu`` (n, 3) unit vectors towards the satellites; walls carry extended heights.
    """
    n = len(sat_az_rad)
    edges = top_edges(walls, antenna_enu_m)
    flags = nlos_flags(edges, sat_az_rad, sat_el_rad, cfg.margin_deg) if len(edges) else np.zeros(n, bool)
    action = np.full(n, LOS, dtype="<U12")
    excess = np.zeros(n)
    var = np.zeros(n)
    idx = np.nonzero(flags)[0]
    if idx.size:
        best = np.full(idx.size, np.inf)
        si, _, _, exc = specular_reflections(np.asarray(antenna_enu_m, float), sat_dir_enu[idx], walls,
                                             cfg.max_reflection_distance_m)
        np.minimum.at(best, si, exc)
        has = np.isfinite(best)
        action[idx[has]] = CORRECTED
        excess[idx[has]] = best[has]
        var[idx[has]] = cfg.correction_sigma_m**2
        if cfg.no_reflector == NoReflector.EXCLUDE:
            action[idx[~has]] = EXCLUDED
            var[idx[~has]] = np.inf
        else:
            action[idx[~has]] = DOWNWEIGHTED
            var[idx[~has]] = cfg.downweight_sigma_m**2
    return NlosDecision(flags, action, excess, var, edges)
