# `pgnss calibrate` (no CONFIG) pools this and run_calibration_canyon.yaml: the LiDAR front end on
# the second calibration canyon, whose truth gives match errors the covariance is fitted to.
name: calibration_canyon_b
dataset:
  kind: simulated
  scenario: calibration_canyon_b.yaml
methods: [wls, fusion_fixed_lag, fusion_batch]
graph:
  lag_s: 20.0
