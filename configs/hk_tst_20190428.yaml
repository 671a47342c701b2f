# UrbanNav-HK Tsim Sha Tsui, 2019-04-28: u-blox L1 rover (GPS + BeiDou), SPAN-CPT ground truth
# for 485 s of the 29 min. No base station is available for this file. With the KML building
# model of hk-tst-20210517 (kept aside: the city methods' defaults were chosen on the 2021 M8T).
name: hk_tst_20190428
dataset:
  kind: rinex
  rover_obs: ../../shared/data/hk-tst-20190428/COM3_190428_124409.obs
  nav: [../../shared/data/hk-tst-20190428/hksc1180.19n, ../../shared/data/hk-tst-20190428/hksc1180.19b]
  truth: ../../shared/data/hk-tst-20190428/groundTruth_TST.csv
  truth_label: SPAN-CPT ground truth
  systems: GC
  # the real KML model of TST East (hk-tst-20210517's; the 2019 drive passes through it)
  city_model: ../../shared/data/hk-tst-20210517/demo_HK_TST_fix.kml
methods: [ls, wls, fgo_batch, fgo_fixed_lag, wls_city, fgo_city_batch, fgo_city_fixed_lag]
