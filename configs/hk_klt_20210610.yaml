# Hong Kong Kowloon Tong, 2021-06-10: u-blox F9P rover and the HKSC reference station (4.2 km).
# There is no ground truth: the reference is RTKLIB's kinematic solution (not truth; compare
# with care). The graph uses double differences against the base.
name: hk_klt_20210610
dataset:
  kind: rinex
  rover_obs: ../../shared/data/hk-klt-20210610/20210610.klt1.ublox.f9p.obs
  nav: [../../shared/data/hk-klt-20210610/hksc1610.nav]
  base_obs: ../../shared/data/hk-klt-20210610/hksc1610.obs
  truth: ../../shared/data/hk-klt-20210610/peers/klt_kin_demo5EX251.pos
  truth_label: RTKLIB kinematic solution (a reference, not truth)
  systems: GEC
methods: [ls, wls, dgnss, fgo_batch, fgo_fixed_lag]
graph:
  pseudorange_mode: double_difference
