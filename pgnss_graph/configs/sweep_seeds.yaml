# Seed sweep (issue 15): the main methods on 8 cities of the short canyon drive, each a
# different draw of the street grid, buildings, traffic and signals (`pgnss sweep sweep_seeds`).
# Seeds 21-28: none of them was used to tune anything (the calibration canyons are seeds 3 and 5
# of the urban canyon, the kept-aside one 11).
name: sweep_seeds
scenarios: [run_short_test.yaml]
seeds: [21, 22, 23, 24, 25, 26, 27, 28]
methods: [wls, fgo_fixed_lag, fgo_batch, fusion_fixed_lag, fusion_batch, ukf]
# Paired per seed as a - b (and on the epochs both have a fix for: h_mean_common_m). A run of
# fusion_fixed_lag writes two trajectories: the zero-delay estimate (fusion_fixed_lag_filter,
# what a filter gives) and the lag-smoothed one; a run of the UKF, a filter on the same front
# end, writes its pass smoothed offline too (ukf_smoothed). Like for like: filter vs filter and
# offline smoother vs offline smoother.
pairings:
  - [fusion_fixed_lag_filter, ukf]   # filter vs filter: both causal, zero delay
  - [fusion_batch, ukf_smoothed]     # smoother vs smoother: both offline, over the whole drive
  - [fusion_fixed_lag, ukf]          # the graph's lag-smoothed estimate vs the filter
  - [fusion_batch, ukf]              # offline smoother vs the filter
  - [ukf_smoothed, ukf]              # what smoothing gives the filter
  - [fusion_batch, fgo_batch]        # what LiDAR odometry + city model add, offline
  - [fusion_fixed_lag, fgo_fixed_lag]
  - [fgo_batch, wls]                 # the graph over the snapshot solution
