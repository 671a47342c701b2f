# Like-for-like sweep (issue 15, part 3): the fusion graph and the UKF on the same sensors.
# By default the graph runs a constant-velocity model between epochs while the UKF propagates
# with the IMU, and the UKF's IMU noise is a consumer MEMS grade whatever the data set's IMU is.
# Here the graph preintegrates the IMU too (fusion.imu), and the UKF's IMU noise is either its
# consumer default or the data set's own grade (ukf.imu_grade: dataset; the simulator's
# default IMU is automotive grade). Both use GNSS, LiDAR odometry and the city-model matches.
name: sweep_like_for_like
scenarios: [run_short_test.yaml]
seeds: [21, 22, 23, 24, 25, 26, 27, 28]
methods: [fusion_fixed_lag, fusion_batch, ukf]
fixed:
  fusion.imu: true
overrides:
  ukf.imu_grade: [null, dataset]
pairings:
  - [fusion_fixed_lag_filter, ukf]   # filter vs filter, same sensors
  - [fusion_batch, ukf_smoothed]     # smoother vs smoother, same sensors
  - [fusion_fixed_lag, ukf]          # the lag-smoothed graph vs the filter
