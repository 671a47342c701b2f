"""IMU preintegration between GNSS epochs: GTSAM's native ``ImuFactor`` on real samples.

The samples (body frame after the IMU extrinsic) between two state times are preintegrated
with ``PreintegratedImuMeasurements`` in the local ENU frame (gravity -z, 9.80665 m/s^2, the
Earth rate neglected: 7.3e-5 rad/s, below an automotive gyro's bias); a sample's interval is
clipped to the state interval, so the states need not sit on IMU time stamps. The bias is a
random walk between consecutive epochs (``BetweenFactorConstantBias``). The integration
covariance is 1e-4 m^2/s (1 cm per sqrt(s)): it stands for the neglected Earth rate and the
sample-and-hold integration, and keeps iSAM2's factorisation well conditioned next to the weak
start-up priors (with 1e-8 the fixed-lag smoother stopped on an indeterminate system at epoch 2
of the short drive; the batch, damped by LM, did not).
"""

from __future__ import annotations

import gtsam
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..sensors.imu import ImuStream

GRAVITY_M_S2 = 9.80665


class ImuNoise(BaseModel):
    """Continuous-time noise densities of the IMU and its bias random walks (body frame)."""

    model_config = ConfigDict(extra="forbid")
    accel_noise_m_s2_sqrt_hz: float = Field(1.0e-3, gt=0)
    gyro_noise_rad_s_sqrt_hz: float = Field(1.0e-4, gt=0)
    accel_bias_rw_m_s3_sqrt_hz: float = Field(1.0e-4, gt=0)
    gyro_bias_rw_rad_s2_sqrt_hz: float = Field(5.0e-6, gt=0)
    init_accel_bias_sigma_m_s2: float = Field(0.05, gt=0)
    init_gyro_bias_sigma_rad_s: float = Field(2.0e-3, gt=0)
    max_gap_s: float = Field(0.1, gt=0, description="longest sample gap preintegrated over")


def imu_params(noise: ImuNoise) -> gtsam.PreintegrationParams:
    p = gtsam.PreintegrationParams.MakeSharedU(GRAVITY_M_S2)
    p.setAccelerometerCovariance(np.eye(3) * noise.accel_noise_m_s2_sqrt_hz ** 2)
    p.setGyroscopeCovariance(np.eye(3) * noise.gyro_noise_rad_s_sqrt_hz ** 2)
    p.setIntegrationCovariance(np.eye(3) * 1e-4)
    return p


def preintegrate(stream: ImuStream, t0_s: float, t1_s: float, params: gtsam.PreintegrationParams,
                 bias: gtsam.imuBias.ConstantBias | None = None) -> gtsam.PreintegratedImuMeasurements:
    """Preintegrated measurements over [t0, t1]: sample k holds over [t_k, t_k+1), clipped."""
    pim = gtsam.PreintegratedImuMeasurements(params, bias or gtsam.imuBias.ConstantBias())
    t = stream.t_s
    i0 = max(int(np.searchsorted(t, t0_s, "right")) - 1, 0)
    i1 = int(np.searchsorted(t, t1_s, "left"))
    for k in range(i0, min(i1, t.size - 1) + 1):
        a = max(t[k], t0_s)
        b = min(t[k + 1] if k + 1 < t.size else t1_s, t1_s)
        if b > a:
            pim.integrateMeasurement(stream.acc_m_s2[k], stream.gyro_rad_s[k], b - a)
    return pim


def imu_factor(xi: int, vi: int, xj: int, vj: int, bi: int, pim: gtsam.PreintegratedImuMeasurements
               ) -> gtsam.NonlinearFactor:
    return gtsam.ImuFactor(xi, vi, xj, vj, bi, pim)


def bias_between_factor(bi: int, bj: int, dt_s: float, noise: ImuNoise) -> gtsam.NonlinearFactor:
    sig = np.r_[np.full(3, noise.accel_bias_rw_m_s3_sqrt_hz), np.full(3, noise.gyro_bias_rw_rad_s2_sqrt_hz)]
    return gtsam.BetweenFactorConstantBias(bi, bj, gtsam.imuBias.ConstantBias(),
                                           gtsam.noiseModel.Diagonal.Sigmas(sig * np.sqrt(max(dt_s, 1e-3))))


def bias_prior_factor(bi: int, noise: ImuNoise) -> gtsam.NonlinearFactor:
    sig = np.r_[np.full(3, noise.init_accel_bias_sigma_m_s2), np.full(3, noise.init_gyro_bias_sigma_rad_s)]
    return gtsam.PriorFactorConstantBias(bi, gtsam.imuBias.ConstantBias(), gtsam.noiseModel.Diagonal.Sigmas(sig))


__all__ = ["ImuNoise", "ImuStream", "imu_params", "preintegrate", "imu_factor", "bias_between_factor",
           "bias_prior_factor", "GRAVITY_M_S2"]
