# The main job (what `pgnss run` does without a configuration): the built-in urban canyon.
name: urban_canyon
dataset:
  kind: simulated
  scenario: urban_canyon.yaml
methods: [ls, wls, wls_nc, dgnss, fgo_batch, fgo_fixed_lag, fusion_batch, fusion_fixed_lag, ukf]
graph:
  lag_s: 20.0
