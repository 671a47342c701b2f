# `pgnss calibrate` (no CONFIG) pools this and run_calibration_canyon_b.yaml: the LiDAR front end on
# the calibration canyon, whose truth gives the match errors the covariance is fitted to.
name: calibration_canyon
dataset:
  kind: simulated
  scenario: calibration_canyon.yaml
methods: [wls, fusion_fixed_lag, fusion_batch]
graph:
  lag_s: 20.0
