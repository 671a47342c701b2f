"""The simulated city's terrain: a smooth height field with street grades up to a set maximum.

The height is a sum of three plane waves of random direction, wavelength and phase,

    h(x, y) = sum_k a_k sin(k_k . (x, y) + phi_k),

scaled so that the steepest slope anywhere, |grad h| <= sum_k a_k |k_k|, is the configured
``max_grade`` (rise over run): Hong Kong's streets climb 5-10 %. Height, gradient and Hessian
are analytic, so the vehicle that follows the terrain has a velocity and acceleration that
integrate back to its position (the IMU model needs them) and a pitch and roll from the grade.
A ``max_grade`` of 0 is the flat world of wave 1.
"""

from __future__ import annotations

import numpy as np


class Terrain:
    """h(x, y) in metres above the ENU origin's plane.

    Parameters
    ----------
    max_grade : steepest slope (m/m); 0: flat
    wavelength_m : (min, max) of the waves' wavelengths
    rng : draws the directions, wavelengths and phases
    """

    def __init__(self, max_grade: float, wavelength_m: tuple[float, float], rng: np.random.Generator,
                 n_waves: int = 3) -> None:
        ang = rng.uniform(0, np.pi, n_waves)
        lam = rng.uniform(*wavelength_m, n_waves)
        self.k = (2 * np.pi / lam)[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])  # (w, 2)
        self.phase = rng.uniform(0, 2 * np.pi, n_waves)
        w = rng.uniform(0.5, 1.0, n_waves)
        kn = np.linalg.norm(self.k, axis=1)
        # sum a_k |k_k| = max_grade bounds the slope everywhere.
        self.a = max_grade * w / np.sum(w * kn) if max_grade > 0 else np.zeros(n_waves)
        self.max_grade = float(max_grade)

    @property
    def flat(self) -> bool:
        return self.max_grade == 0.0

    def _arg(self, xy: np.ndarray) -> np.ndarray:
        return np.asarray(xy, float)[..., :2] @ self.k.T + self.phase  # (..., w)

    def height_m(self, xy: np.ndarray) -> np.ndarray:
        """(...,) height at points (..., 2) (or (..., 3): z ignored)."""
        return np.sin(self._arg(xy)) @ self.a

    def gradient(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) dh/dx, dh/dy."""
        return (np.cos(self._arg(xy)) * self.a) @ self.k

    def hessian(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2, 2) second derivatives."""
        s = -np.sin(self._arg(xy)) * self.a  # (..., w)
        return np.einsum("...w,wi,wj->...ij", s, self.k, self.k)


def flat_terrain() -> Terrain:
    """A terrain of height 0 everywhere (draws nothing)."""
    t = Terrain.__new__(Terrain)
    t.k = np.zeros((1, 2))
    t.phase = np.zeros(1)
    t.a = np.zeros(1)
    t.max_grade = 0.0
    return t
