# Pseudorange variance model sweep (issue 15, part 4): the Herrera elevation + C/N0 model (the
# default) against the SNR-based one (graph.pseudorange_variance: snr; C/N0 alone, Shetty & Gao's
# covariance; see estimators/settings.py PseudorangeVariance). With the simulated base station
# the fusion solves double differences, whose dense covariance A (R_u + R_b) A^T takes the
# rover variances of the model; fgo_batch solves undifferenced pseudoranges with the same model.
name: sweep_dd_covariance
scenarios: [run_short_test.yaml]
seeds: [21, 22, 23, 24, 25, 26, 27, 28]
methods: [fgo_batch, fusion_fixed_lag, fusion_batch]
overrides:
  graph.pseudorange_variance: [herrera, snr]
pairings:   # snr - herrera per seed, same method
  - ["fusion_batch [graph.pseudorange_variance=snr]", "fusion_batch [graph.pseudorange_variance=herrera]"]
  - ["fusion_fixed_lag [graph.pseudorange_variance=snr]", "fusion_fixed_lag [graph.pseudorange_variance=herrera]"]
  - ["fusion_fixed_lag_filter [graph.pseudorange_variance=snr]",
     "fusion_fixed_lag_filter [graph.pseudorange_variance=herrera]"]
  - ["fgo_batch [graph.pseudorange_variance=snr]", "fgo_batch [graph.pseudorange_variance=herrera]"]
