"""NLOS elimination by ray casting against the city model (Shetty & Gao, Fig. 9).

The line from the antenna to each satellite is cast against the map's triangle mesh; a hit
before the satellite means the direct signal is blocked, so whatever the receiver tracks from
that satellite is NLOS. The decision is made at the current position estimate, with the map a
user has (``city.geojson``), never the simulator's true world.
"""

from __future__ import annotations

import numpy as np

from ..frames import EnuFrame
from .footprints import Footprint
from .mesh import RayScene, extrude


class CityVisibility:
    """Line-of-sight test of antenna-to-satellite rays against extruded footprints.

    Parameters
    ----------
    footprints : the map, ENU metres
    margin_m : the antenna is lifted by this much before casting, so a ray starting on a roof
        edge or a map wall the antenna is (wrongly) inside does not hit its own start
    """

    def __init__(self, footprints: list[Footprint], margin_m: float = 0.05) -> None:
        mesh, _ = extrude(footprints)
        self.scene = RayScene(mesh)
        self.margin_m = margin_m
        self.n_buildings = len(footprints)

    def blocked(self, antenna_enu_m: np.ndarray, sat_dir_enu: np.ndarray) -> np.ndarray:
        """(n,) True where the ray from the antenna along each unit direction hits the model.

        Parameters
        ----------
        antenna_enu_m : (3,) or (n, 3) antenna positions, ENU metres
        sat_dir_enu : (n, 3) unit line-of-sight vectors to the satellites, ENU
        """
        d = np.asarray(sat_dir_enu, float).reshape(-1, 3)
        o = np.broadcast_to(np.asarray(antenna_enu_m, float).reshape(-1, 3), d.shape).copy()
        o[:, 2] += self.margin_m
        return self.scene.blocked(o, d)

    def blocked_ecef(self, frame: EnuFrame, antenna_ecef_m: np.ndarray, sat_ecef_m: np.ndarray) -> np.ndarray:
        """Same, with the antenna (3,) and satellites (n, 3) in ECEF metres."""
        ant = frame.to_enu(np.asarray(antenna_ecef_m, float).reshape(1, 3))[0]
        los_ecef = np.asarray(sat_ecef_m, float).reshape(-1, 3) - np.asarray(antenna_ecef_m).reshape(1, 3)
        s = los_ecef @ frame.R_enu_ecef.T
        s /= np.linalg.norm(s, axis=1, keepdims=True)
        return self.blocked(ant, s)


__all__ = ["CityVisibility"]
