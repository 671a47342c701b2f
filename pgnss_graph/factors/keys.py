"""Variable keys of the navigation graph."""

from __future__ import annotations

import gtsam

_CLOCK_CHARS = {"G": "g", "C": "b", "E": "e", "J": "j"}
_SD_CLOCK_CHARS = {"G": "h", "C": "k", "E": "f", "J": "q"}


def X(k: int) -> int:
    """Pose3 T_enu_body at epoch k."""
    return gtsam.symbol("x", k)


def V(k: int) -> int:
    """Point3 body velocity in ENU at epoch k (m/s)."""
    return gtsam.symbol("v", k)


def D(k: int) -> int:
    """Receiver clock drift at epoch k (s/s), common to all constellations (one oscillator)."""
    return gtsam.symbol("d", k)


def C(system: str, k: int) -> int:
    """Receiver clock bias of a constellation at epoch k (seconds)."""
    return gtsam.symbol(_CLOCK_CHARS[system], k)


def K(system: str, k: int) -> int:
    """Rover-minus-base clock difference of a constellation at epoch k (seconds), free per epoch."""
    return gtsam.symbol(_SD_CLOCK_CHARS[system], k)


def B(k: int) -> int:
    """IMU bias (gtsam.imuBias.ConstantBias) at epoch k."""
    return gtsam.symbol("i", k)


CLOCK_KEY_CHARS = tuple(_CLOCK_CHARS.values()) + tuple(_SD_CLOCK_CHARS.values()) + ("d",)
