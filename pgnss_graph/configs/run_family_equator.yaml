# Scenario family (issue 17): every main method on family_equator.yaml, a test city (never tuned on).
name: family_equator
dataset:
  kind: simulated
  scenario: family_equator.yaml
methods: [wls, wls_nc, fgo_batch, fgo_fixed_lag, fusion_batch, fusion_fixed_lag, ukf]
graph:
  lag_s: 20.0
