# Scenario family (issue 17), a test city never tuned on: the southern hemisphere (Sydney,
# 33.9 S), mixed heights (12-200 m, a wide spread), medium streets, left-hand traffic, an
# HDL-32E-like LiDAR, an automotive IMU.
name: family_southern
seed: 107
origin: {lat_deg: -33.8688, lon_deg: 151.2093, height_m: 20.0}
city:
  n_blocks_east: 4
  n_blocks_north: 4
  block_size_m: [60.0, 100.0]
  street_width_m: [15.0, 25.0]
  height_median_m: 45.0
  height_sigma_log: 0.8
  height_range_m: [12.0, 200.0]
  buildings_per_block: [2, 5]
vehicle: {loop_blocks: [2, 1], loop_start_block: [1, 1], duration_s: 90.0, lane_offset_left_m: 3.0}
traffic: {n_buses: 6, n_cars: 12}
lidar: {n_beams: 32, vertical_fov_deg: [-30.0, 10.0], columns: 1024}
imu: {grade: automotive}
