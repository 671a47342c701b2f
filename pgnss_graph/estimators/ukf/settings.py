"""Noise, initialisation and unscented-transform settings of the reference UKF."""

from __future__ import annotations

import math
from typing import Optional

from pydantic import BaseModel, ConfigDict, Field


#: datasheet figures of three IMU grades (those the simulator offers, ``scenario.imu.grade``): the
#: white-noise densities (gyro rad/s/sqrt(Hz), accelerometer m/s^2/sqrt(Hz)), the bias random
#: walks (rad/s^2/sqrt(Hz), m/s^3/sqrt(Hz)) and the turn-on bias sigmas (rad/s, m/s^2)
IMU_GRADE_NOISE: dict[str, dict[str, float]] = {
    "consumer": {"gyro_noise_rad_s_sqrt_hz": 3.0e-4, "accel_noise_m_s2_sqrt_hz": 4.0e-3,
                 "gyro_bias_rw_rad_s2_sqrt_hz": 4.0e-5, "accel_bias_rw_m_s3_sqrt_hz": 4.0e-4,
                 "init_gyro_bias_sigma_rad_s": math.radians(0.3), "init_accel_bias_sigma_m_s2": 0.08},
    "automotive": {"gyro_noise_rad_s_sqrt_hz": 1.0e-4, "accel_noise_m_s2_sqrt_hz": 1.0e-3,
                   "gyro_bias_rw_rad_s2_sqrt_hz": 5.0e-6, "accel_bias_rw_m_s3_sqrt_hz": 1.0e-4,
                   "init_gyro_bias_sigma_rad_s": math.radians(0.05), "init_accel_bias_sigma_m_s2": 0.02},
    "tactical": {"gyro_noise_rad_s_sqrt_hz": 5.0e-6, "accel_noise_m_s2_sqrt_hz": 2.5e-4,
                 "gyro_bias_rw_rad_s2_sqrt_hz": 1.0e-7, "accel_bias_rw_m_s3_sqrt_hz": 1.0e-5,
                 "init_gyro_bias_sigma_rad_s": math.radians(0.0003), "init_accel_bias_sigma_m_s2": 0.003},
}


class UkfSettings(BaseModel):
    """Noise, initialisation and unscented-transform settings of the reference UKF.

    Noise densities are continuous-time (per sqrt(Hz)); the defaults are a consumer-grade MEMS
    IMU (the simulator's ``consumer`` grade), deliberately not optimistic. ``imu_grade`` takes
    the IMU figures of a grade instead (:data:`IMU_GRADE_NOISE`; 'dataset': the grade a
    simulated data set was made with, so that the filter's IMU model matches the IMU the graph's
    preintegration sees); figures the configuration changed from their defaults are kept.
    """

    model_config = ConfigDict(extra="forbid")
    imu_grade: Optional[str] = Field(None, pattern="^(consumer|automotive|tactical|dataset)$",
                                     description="IMU noise of this grade (None: the figures below)")
    # IMU noise (body frame)
    gyro_noise_rad_s_sqrt_hz: float = Field(3.0e-4, gt=0)
    accel_noise_m_s2_sqrt_hz: float = Field(4.0e-3, gt=0)
    gyro_bias_rw_rad_s2_sqrt_hz: float = Field(4.0e-5, gt=0)
    accel_bias_rw_m_s3_sqrt_hz: float = Field(4.0e-4, gt=0)
    imu_offset_rw_rad_sqrt_s: float = Field(1.0e-4, gt=0, description="random walk of q_ig")
    earth_rate: bool = Field(True, description="remove the Earth rotation seen by the gyro")
    predict_interval_s: float = Field(0.02, ge=0, description="IMU samples sharing one unscented "
                                      "transform (0: one per sample)")
    # no-IMU prediction (constant velocity, attitude random walk)
    cv_accel_psd_m2_s3: float = Field(1.0, gt=0)
    cv_rot_psd_rad2_s: float = Field(0.05, gt=0)
    # initial standard deviations
    init_pos_sigma_m: float = Field(20.0, gt=0, description="averaged SPP at the start: urban "
                                    "snapshot fixes are tens of metres off (the paper starts in open sky)")
    # ... at least this many times the averaged fixes' own scatter, per axis: a static start in
    # a deep canyon repeats one NLOS-laden fix (the 16-beam canyon: 340 m too high, scatter 89 m
    # with the first epoch) and a 20 m sigma kept the filter there for 40 s
    init_spread_factor: float = Field(3.0, ge=0)
    init_vel_sigma_m_s: float = Field(0.3, gt=0)
    init_roll_pitch_sigma_rad: float = Field(0.03, gt=0)
    init_yaw_sigma_rad: float = Field(0.1, gt=0, description="yaw from the IMU orientation")
    init_gyro_bias_sigma_rad_s: float = Field(0.005, gt=0)
    init_accel_bias_sigma_m_s2: float = Field(0.1, gt=0)
    init_imu_offset_roll_pitch_sigma_rad: float = Field(0.02, gt=0)
    init_imu_offset_yaw_sigma_rad: float = Field(0.1, gt=0)
    # initialisation (S VI-C: static start, averaged GNSS and IMU)
    static_init_s: float = Field(2.0, ge=0, description="averaging window at the start")
    # the fixes averaged must each be consistent with their own pseudoranges (gnss.consistency):
    # a filter started 340 m off with 20 m (the 16-beam canyon's first fixes, each
    # an NLOS-laden fix with 3-8 redundant measurements) took 40 s to converge, its GNSS
    # updates seeing the height through differences of high satellites only
    init_consistency_probability: Optional[float] = Field(0.99, gt=0, lt=1, description="chi-square "
                                                          "test of a start-up fix (None: any fix)")
    init_min_redundancy: int = Field(2, ge=1, description="measurements beyond the unknowns a start-up fix needs")
    heading_min_speed_m_s: float = Field(1.5, gt=0, description="Doppler speed for a heading")
    heading_init_distance_m: float = Field(15.0, gt=0, description="GNSS displacement for a heading")
    # measurements
    use_imu_orientation: bool = True
    # A floor: where the AHRS message states a larger error for itself, that is used.
    orientation_sigma_rad: tuple[float, float, float] = (0.02, 0.02, 0.05)
    use_odometry: bool = True
    use_city_model: bool = True
    use_gnss: bool = True
    # unscented transform (scaled, Van der Merwe)
    alpha: float = Field(0.5, gt=0, le=1)
    beta: float = Field(2.0, ge=0)
    kappa: float = 0.0
    gate_probability: Optional[float] = Field(0.9999, gt=0, lt=1, description="None: no gating")
    # after this many odometry intervals in a row refused because the filter's own prediction
    # contradicts them, the next is applied ungated (None: never). A wrong registration is an
    # outlier among good ones; a prediction that contradicts every interval is the filter's own
    # error, and refusing the intervals locks it out of what would correct it (family_midtown,
    # consumer IMU: 69 of 76 refused from the start, the UKF 52 m off, 130 m at its worst). 3:
    # one more than the longest run of refusals on the calibration canyons (2; there the rule
    # never acts). Measured: midtown 51.96 -> 2.27 m; the calibration canyons, the built-in
    # canyon, the open area and the other six family members unchanged.
    odometry_lockout_after: Optional[int] = Field(3, ge=1)
    max_exclusions: int = Field(3, ge=0, description="GNSS satellites excluded per epoch, at most")

    def with_imu_grade(self, grade: str) -> "UkfSettings":
        """These settings with the IMU figures of ``grade`` where the configuration left them
        at their defaults (a figure changed from its default wins: by value, not by whether a
        file named it, since a resolved configuration names every key)."""
        if grade not in IMU_GRADE_NOISE:
            raise ValueError(f"unknown IMU grade {grade!r} (one of {', '.join(IMU_GRADE_NOISE)})")
        fields = type(self).model_fields
        figures = {k: v for k, v in IMU_GRADE_NOISE[grade].items() if getattr(self, k) == fields[k].default}
        return self.model_copy(update=figures)
