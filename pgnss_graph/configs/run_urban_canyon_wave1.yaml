# The main job on the built-in canyon with the wave-1 physics (urban_canyon_wave1.yaml), for comparison.
name: urban_canyon_wave1
dataset:
  kind: simulated
  scenario: urban_canyon_wave1.yaml
methods: [ls, wls, wls_nc, dgnss, fgo_batch, fgo_fixed_lag, fusion_batch, fusion_fixed_lag, ukf]
graph:
  lag_s: 20.0
fusion:
  # the match covariance `pgnss calibrate` fitted on the wave-1 calibration canyons (flat ground);
  # the default is fitted on today's physics
  covariance: {scale: 5.60, floor_h_m: 0.862, floor_v_m: 0.0}
