# The scenario family as a sweep (issue 17; `pgnss sweep sweep_family`): the seven test cities
# of other kinds (family_*.yaml: never tuned or calibrated on), each city one sample. Each member
# keeps its own seed (add `seeds:` for more draws of every city); `pool_scenarios` adds means and
# paired comparisons over the cities to each city's own figures. `pgnss family RUN_DIR...` checks
# single runs of the members against the issue's bounds; this gives the same runs' statistics.
name: sweep_family
scenarios: [run_family_arctic.yaml, run_family_equator.yaml, run_family_midtown.yaml, run_family_nordic.yaml,
            run_family_old_town.yaml, run_family_southern.yaml, run_family_supertall.yaml]
methods: [wls, wls_nc, fgo_fixed_lag, fgo_batch, fusion_fixed_lag, fusion_batch, ukf]
pool_scenarios: true
pairings:
  - [wls_nc, wls]                    # the corrections over the drive (the bound is on the corrected epochs: pgnss family)
  - [fusion_fixed_lag_filter, ukf]   # filter vs filter: both causal, zero delay
  - [fusion_batch, ukf_smoothed]     # smoother vs smoother
  - [fusion_fixed_lag, ukf]          # the graph's lag-smoothed estimate vs the filter
  - [fusion_batch, ukf]
  - [fusion_batch, fgo_batch]        # what LiDAR odometry + city model add, offline
  - [fusion_fixed_lag, fgo_fixed_lag]
  - [fgo_batch, wls]
