"""The reference Unscented Kalman Filter of Shetty & Gao, section VI (S(23)-(32)).

State (S(23)), all in the local ENU frame of :class:`~pgnss_graph.frames.EnuFrame`:

==============  =====  =================================================================
block           dim    meaning
==============  =====  =================================================================
``p``           3      body-origin position, ENU metres
``v``           3      body velocity, ENU m/s
``theta``       3      R = R_enu_body (quaternion q_ug of the paper), perturbed on the right:
                       R = R_hat Exp(delta), delta in the body frame (GTSAM's convention)
``b_w``         3      gyroscope bias, body frame, rad/s
``b_a``         3      accelerometer bias, body frame, m/s^2
``theta_ig``    3      R_ig: IMU-orientation reference frame <- ENU (q_ig of the paper), right
                       perturbation; the AHRS orientation measures R_ig R_enu_body (S(30))
``clone_p``     3      (between epochs) position of the previous GNSS epoch, see below
``clone_theta`` 3      (between epochs) R_enu_body of the previous GNSS epoch
==============  =====  =================================================================

The filter is an *error-state* UKF on the manifold: sigma points are the nominal state
retracted by the columns of sqrt((n + lambda) P) in the 18- (or 24-) dimensional tangent space
(rotations by R Exp(delta)); means of propagated rotations are iterative weighted averages on
SO(3) (:func:`rotation_mean`) and deviations are Log(R_mean^T R_i). Everything that is a vector
(including the generic case, used by the linear-Gaussian test) goes through the same code.

Prediction (S(24)-(25)): the IMU rates and specific forces drive the kinematics of every sigma
point, R' = R Exp((w_m - b_w - R^T w_ie) dt), a = R (a_m - b_a) + g, p' = p + v dt + a dt^2 / 2,
v' = v + a dt (g = (0, 0, -9.80665) m/s^2 as in :mod:`pgnss_graph.sim.imu`; w_ie is the Earth
rate, which a tactical gyro sees and the ENU frame does not rotate with). Process noise is
additive in the tangent space, from the noise densities (white-noise acceleration couples p and
v). Consecutive IMU samples within ``predict_interval_s`` share one unscented transform (each
sigma point is still integrated sample by sample); the rotation-noise leakage into velocity
inside such a chunk is neglected (second order in the chunk length). Without an IMU, a constant-
velocity model with attitude random walk takes its place.

Corrections:

- LiDAR odometry S(26)-(27): the relative pose between the previous and the current epoch. The
  paper relates it to "the previous filter estimate", i.e. holds the previous pose fixed; that
  ignores the previous pose's uncertainty and its correlation with the current state, makes the
  filter over-confident, and even makes absolute position look observable without GNSS (see
  :mod:`.observability`). This filter uses **stochastic cloning** instead (Roumeliotis &
  Burdick 2002): after each epoch the pose (p, theta) is copied into the state with its full
  cross-covariance; the next odometry is an ordinary measurement of the pair, error
  Log(T_meas^-1 T_clone^-1 T) (:func:`~pgnss_graph.factors.lidar_odometry.between_error`,
  the graph's own model), covariance in the Pose3 tangent [rot, trans]. Passing ``pose_prev``
  reproduces the paper's fixed-previous-pose form.
- City-model matching S(28): position prior on p with the ENU covariance the front end already
  rotated (S(32)). (S(29), an orientation from the match, is not produced by the front end.)
- IMU orientation S(30): Log(R_meas^T R_ig R).
- GNSS double differences S(31) with the dense covariance S(22)/(32): per constellation, the
  reference satellite is the highest-elevation one with a single difference (DESIGN 3); the
  prediction *is* :func:`~pgnss_graph.factors.double_difference.dd_error` on each sigma point's
  pose (exact ranges with the Sagnac term, lever arm) and the covariance
  :func:`~pgnss_graph.factors.double_difference.dd_covariance` (the epoch's ``sd_sigma_m``
  already contains the base variance; both take the graph's ``pseudorange_variance``: Herrera's
  elevation + C/N0 model by default, Shetty & Gao's SNR form of their eqs. 20-21 with ``snr``,
  which real double differences fit less well: README, ``pgnss dd-consistency``). The graph
  (:mod:`.gnss_graph`) carries the same information as single differences with a free clock
  difference; eliminating that clock is exactly this DD, whichever satellite is the reference
  (the update is invariant to the choice).
- Undifferenced pseudoranges (no base): the receiver clock is **eliminated by differencing
  between the satellites of each constellation** (same operator, same functions, with the
  pseudoranges in place of the single differences). That is the same information as one free
  clock per constellation and epoch, and keeps clock states out of the filter; what it gives
  up is the clock's continuity between epochs (a clock model would add a little information).

After an update the mean moves by K nu (retracted on the manifold) and the covariance stays in
the tangent space of the prior mean: the first-order covariance transport of the reset is
neglected, as usual for error-state filters with small corrections.

Innovation gating: each update can be rejected by its normalised innovation squared
(``gate_probability``); the GNSS updates then exclude the worst satellite and retry.

Offline, :mod:`.smoother` smooths a pass of the filter (unscented Rauch-Tung-Striebel): between a
posterior and the next prediction the filter tracks :attr:`SigmaPointFilter.transition` (the
statistical linearisation of each unscented prediction, the exact maps of the clone), which is
all the smoother needs beside the filter's own predictions and posteriors.
"""

from .filter import (CLONE_BLOCKS, GRAVITY_ENU_M_S2, NAV_BLOCKS, DifferencedModel, Ukf, clone_pose_of,
                     differenced_model, earth_rate_enu, pose_of, roll_pitch_from_gravity)
from .settings import UkfSettings
from .sigma_points import Block, SigmaPointFilter, State, StateBatch, StateLayout, UpdateInfo, vector_layout
from .smoother import SmootherStep, rts_smooth
from .so3 import rotation_mean, so3_exp, so3_log

__all__ = ["UkfSettings", "Ukf", "SigmaPointFilter", "StateLayout", "State", "StateBatch", "Block",
           "UpdateInfo", "DifferencedModel", "differenced_model", "rotation_mean", "so3_exp", "so3_log",
           "vector_layout", "pose_of", "clone_pose_of", "roll_pitch_from_gravity", "earth_rate_enu",
           "GRAVITY_ENU_M_S2", "NAV_BLOCKS", "CLONE_BLOCKS", "SmootherStep", "rts_smooth"]
