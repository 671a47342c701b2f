# Lag and robust-kernel sweep (issue 15): the fixed-lag smoother's window (graph.lag_s, s) and
# the pseudorange M-estimator (graph.pseudorange_robust.kernel; k stays 2.0, on the whitened
# error) over 8 seeds of the short canyon drive (`pgnss sweep sweep_lag`). The fusion's graph
# takes the same settings. 3 x 2 variants x 8 seeds x 2 methods = 96 cells.
name: sweep_lag
scenarios: [run_short_test.yaml]
seeds: [21, 22, 23, 24, 25, 26, 27, 28]
methods: [fgo_fixed_lag, fusion_fixed_lag]
overrides:
  graph.lag_s: [5, 10, 20]
  graph.pseudorange_robust.kernel: [huber, cauchy]
# a - b per seed: within each (lag, kernel) variant, or across two ('name [variant]')
pairings:
  - [fusion_fixed_lag, fgo_fixed_lag]
  - [fusion_fixed_lag, fusion_fixed_lag_filter]   # what the lag buys over the zero-delay estimate
  - ["fusion_fixed_lag [graph.lag_s=5 graph.pseudorange_robust.kernel=cauchy]",
     "fusion_fixed_lag [graph.lag_s=20 graph.pseudorange_robust.kernel=cauchy]"]
  - ["fusion_fixed_lag [graph.lag_s=20 graph.pseudorange_robust.kernel=huber]",
     "fusion_fixed_lag [graph.lag_s=20 graph.pseudorange_robust.kernel=cauchy]"]
