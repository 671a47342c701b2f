# The main job (what `pgnss run` does without a configuration): the built-in urban canyon.
name: urban_canyon
dataset:
  kind: simulated
  scenario: urban_canyon.yaml
methods: [ls, wls, dgnss, fgo_batch, fgo_fixed_lag]
graph:
  lag_s: 20.0
