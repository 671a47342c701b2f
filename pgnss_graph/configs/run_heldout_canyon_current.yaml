# Every method on the kept-aside canyon (seed 11): the check that tuning and calibration on the
# built-in and calibration canyons carry over to a city they never saw.
name: heldout_canyon_current
dataset:
  kind: simulated
  scenario: heldout_canyon_current.yaml
methods: [ls, wls, wls_nc, dgnss, fgo_batch, fgo_fixed_lag, fusion_batch, fusion_fixed_lag, ukf]
graph:
  lag_s: 20.0
