# Scenario family (issue 17): every main method on family_nordic.yaml, a test city (never tuned on).
name: family_nordic
dataset:
  kind: simulated
  scenario: family_nordic.yaml
methods: [wls, wls_nc, fgo_batch, fgo_fixed_lag, fusion_batch, fusion_fixed_lag, ukf]
graph:
  lag_s: 20.0
