"""Settings of the graph estimators (pydantic: YAML-loadable, unknown keys rejected)."""

from __future__ import annotations

from enum import Enum
from typing import Optional

from pydantic import BaseModel, ConfigDict, Field

from ..factors.robust import Kernel
from ..gnss.noise_scale import NoiseScaleSettings


class PseudorangeMode(str, Enum):
    UNDIFFERENCED = "undifferenced"
    DOUBLE_DIFFERENCE = "double_difference"


class PseudorangeVariance(str, Enum):
    """The pseudorange variance model of the graph's (and the UKF's) GNSS measurements.

    ``herrera``: elevation and C/N0 (``gnss.weighting.herrera_variance_factor``, the snapshot
    WLS's). ``snr``: C/N0 alone, ``snr_floor_m^2 + pseudorange_sigma0_m^2 * 10^(-(C/N0-45)/10)``
    (``gnss.weighting.snr_variance_m2``; Shetty & Gao's SNR-based covariance, eqs. 20-21). With a
    base station the rover's and the base's records both take the chosen model (R_u and R_b of
    the double differences' dense covariance A (R_u + R_b) A^T). How the two fit real double
    differences: ``evaluation.dd_consistency`` and ``pgnss dd-consistency``.
    """

    HERRERA = "herrera"
    SNR = "snr"


class Factorization(str, Enum):
    """How iSAM2 factorises. QR (default): the clocks, in seconds, enter the Doppler factors
    with c/dt and the clock chain with its tiny random walk, so the system's condition number
    is huge, and Cholesky declared it indeterminate at 5 Hz, whenever a constellation had no
    pseudorange from the start (hk-tst-20210517 with its city model) and at the first epoch
    after a 10 s outage of the fusion. The price, measured with Cholesky where it survives: the
    smoothed fixed-lag output 2.39 vs 2.29 m (built-in canyon), 3.77 vs 3.68 m (hk-tst-20190428),
    5.63 vs 4.47 m (hk-tst-20210517 M8T); the zero-delay output within 3 %, the batch equal.
    """

    QR = "qr"
    CHOLESKY = "cholesky"


class RobustSettings(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kernel: Kernel = Kernel.HUBER
    k: float = Field(1.345, gt=0)


class GraphSettings(BaseModel):
    """Noise models, robust kernels and solver options of the navigation graph.

    ``noise_scale``: the pseudorange sigmas (``pseudorange_sigma0_m`` and the variance model)
    scaled online by the residuals at the navigators' predictions (``gnss.noise_scale``; the
    UKF navigator takes the same). Units are in the names. PSDs: ``accel_psd_m2_s3``
    white-noise acceleration (``outage_accel_psd_m2_s3``
    into a state without GNSS measurements); ``rot_psd_rad2_s``
    attitude random walk; ``clock_bias_psd_s2_s`` / ``clock_drift_psd_s2_s3`` receiver clock bias
    and drift random walks.
    """

    model_config = ConfigDict(extra="forbid")
    lag_s: float = Field(20.0, gt=0, description="fixed-lag smoother window")
    elev_mask_deg: float = Field(15.0, ge=0, lt=90)
    cn0_mask_dbhz: float = Field(0.0, ge=0)
    pseudorange_sigma0_m: float = Field(3.0, gt=0, description="herrera: at the zenith and a strong signal; "
                                        "snr: at 45 dB-Hz")
    pseudorange_variance: PseudorangeVariance = PseudorangeVariance.HERRERA
    snr_floor_m: float = Field(0.5, ge=0, description="snr: the sigma that no signal power removes")
    noise_scale: NoiseScaleSettings = NoiseScaleSettings()
    pseudorange_robust: RobustSettings = RobustSettings(kernel=Kernel.CAUCHY, k=2.0)
    pseudorange_mode: PseudorangeMode = PseudorangeMode.UNDIFFERENCED
    use_doppler: bool = True
    doppler_sigma_m_s: float = Field(0.15, gt=0)
    doppler_robust: RobustSettings = RobustSettings(kernel=Kernel.HUBER, k=1.345)
    factorization: Factorization = Factorization.QR
    accel_psd_m2_s3: float = Field(1.0, gt=0)
    outage_accel_psd_m2_s3: float = Field(9.0, gt=0, description="the motion model's acceleration into "
                                          "a state without GNSS (an outage): a car turning a corner pulls "
                                          "3-5 m/s^2, which 1 m^2/s^3 called a 5-sigma event")
    rot_psd_rad2_s: float = Field(0.05, gt=0)
    nonholonomic_sigma_m_s: Optional[float] = Field(None, gt=0, description="None: no constraint "
                                                    "(a Python CustomFactor: slow in long batches)")
    clock_bias_psd_s2_s: float = Field(1e-18, gt=0)
    clock_drift_psd_s2_s3: float = Field(1e-18, gt=0)
    clock_jump_threshold_s: float = Field(1e-5, gt=0)
    isam2_iterations: int = Field(2, ge=1, le=20)
    batch_max_iterations: int = Field(50, ge=1)
    # chosen on the calibration canyon (seed 3): 0 / 1 / 2 rounds 1.57 / 1.49 / 1.36 m in 3 / 11 / 20 s
    batch_passes: int = Field(2, ge=0, le=20, description="fgo_batch rounds re-deciding NLOS at the smoothed "
                              "poses before solving again (0: one solve on the navigator's decisions)")
    marginals: bool = True
