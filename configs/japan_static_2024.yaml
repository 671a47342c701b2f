# Japan, 2024: a static Septentrio mosaic-X5 rover and a base about 1 m away (5 min at 1 Hz).
# Over a 1 m baseline every common error cancels: the double differences are the two receivers'
# noise and multipath, which is what `pgnss dd-consistency` scores a variance model on.
name: japan_static_2024
dataset:
  kind: rinex
  rover_obs: ../../shared/data/japan-static-2024/rover.obs
  nav: [../../shared/data/japan-static-2024/base.nav]
  base_obs: ../../shared/data/japan-static-2024/base.obs
  base_pos_ecef_m: [-3817681.1213, 3562839.4311, 3650159.1593]   # base_position.txt
  truth: ../../shared/data/japan-static-2024/rover_position.txt
  systems: GEC
methods: [wls, dgnss]
graph:
  pseudorange_mode: double_difference
