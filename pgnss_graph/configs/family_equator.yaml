# Scenario family (issue 17), a test city never tuned on: near the equator (1.3 N), sparse
# towers (40-280 m) on wide avenues (28-40 m), left-hand traffic, an Ouster OS1-128-like LiDAR
# (128 beams, +-22.5 deg, 1024 columns), an automotive IMU.
name: family_equator
seed: 104
origin: {lat_deg: 1.2900, lon_deg: 103.8500, height_m: 15.0}
city:
  n_blocks_east: 4
  n_blocks_north: 3
  block_size_m: [90.0, 140.0]
  street_width_m: [28.0, 40.0]
  height_median_m: 110.0
  height_range_m: [40.0, 280.0]
  buildings_per_block: [1, 3]
vehicle: {loop_blocks: [2, 1], loop_start_block: [1, 1], duration_s: 60.0, lane_offset_left_m: 4.0}
traffic: {n_buses: 6, n_cars: 14}
lidar: {n_beams: 128, vertical_fov_deg: [-22.5, 22.5], columns: 1024}
imu: {grade: automotive}
