# `pgnss calibrate` (no CONFIG) runs this: the LiDAR front end on the calibration canyon, whose
# truth gives the match errors the covariance constants are fitted to.
name: calibration_canyon
dataset:
  kind: simulated
  scenario: calibration_canyon.yaml
methods: [wls, fusion_fixed_lag, fusion_batch]
graph:
  lag_s: 20.0
