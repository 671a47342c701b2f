# The main job on the built-in canyon with the issue-14 physics (urban_canyon_current.yaml), for comparison.
name: urban_canyon_current
dataset:
  kind: simulated
  scenario: urban_canyon_current.yaml
methods: [ls, wls, wls_nc, dgnss, fgo_batch, fgo_fixed_lag, fusion_batch, fusion_fixed_lag, ukf]
graph:
  lag_s: 20.0
