# Scenario family (issue 17), a test city never tuned on: a sparse low-rise town at 64 N
# (6-18 m, one or two buildings a block, wide streets), light right-hand traffic, a Pandar
# XT32-like LiDAR (32 beams, -16 / +15 deg), a consumer IMU.
name: family_arctic
seed: 106
origin: {lat_deg: 64.1466, lon_deg: -21.9426, height_m: 30.0}
city:
  n_blocks_east: 4
  n_blocks_north: 3
  block_size_m: [60.0, 90.0]
  street_width_m: [20.0, 40.0]
  height_median_m: 10.0
  height_sigma_log: 0.3
  height_range_m: [6.0, 18.0]
  buildings_per_block: [1, 2]
  podium_height_m: [3.0, 5.0]
vehicle: {loop_blocks: [2, 1], loop_start_block: [1, 1], duration_s: 90.0, lane_offset_left_m: -3.0}
traffic: {n_buses: 1, n_cars: 4}
lidar: {n_beams: 32, vertical_fov_deg: [-16.0, 15.0], columns: 1024}
imu: {grade: consumer}
