# UrbanNav-HK Tsim Sha Tsui, 2021-05-17 (Medium-Urban-1): u-blox M8T rover, SPAN-CPT ground
# truth, and the real KML building model of TST East (39 blocks; about 40 % of the epochs lie
# within 30 m of one: metrics.json and the report split the errors inside and outside it).
# See ../../shared/data/hk-tst-20210517/PROVENANCE.md (no base, no Klobuchar coefficients).
name: hk_tst_20210517_m8t
dataset:
  kind: rinex
  rover_obs: ../../shared/data/hk-tst-20210517/20210517.light-urban.tste.ublox.m8t.GC.obs
  nav: [../../shared/data/hk-tst-20210517/hksc137c.nav]
  truth: ../../shared/data/hk-tst-20210517/groundTruth_TST20210517.csv
  truth_label: SPAN-CPT ground truth
  systems: GC
  city_model: ../../shared/data/hk-tst-20210517/demo_HK_TST_fix.kml
  enu_origin: [22.2990, 114.1780, 1.0]   # the road (the M8T's APPROX POSITION is 300 m off, 59 m up)
methods: [ls, wls, fgo_batch, fgo_fixed_lag, wls_city, fgo_city_batch, fgo_city_fixed_lag]
