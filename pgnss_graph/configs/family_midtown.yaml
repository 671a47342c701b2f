# Scenario family (issue 17), a test city never tuned on: a Manhattan-like grid (40.7 N) of
# long blocks and tall towers (30-330 m), right-hand traffic, heavy traffic, an HDL-64E-like
# LiDAR (64 beams, +2 / -24.9 deg: tops of tall buildings are never seen; 1024 columns), a
# consumer IMU.
name: family_midtown
seed: 105
origin: {lat_deg: 40.7549, lon_deg: -73.9840, height_m: 10.0}
city:
  n_blocks_east: 3
  n_blocks_north: 4
  block_size_m: [70.0, 240.0]
  street_width_m: [18.0, 30.0]
  height_median_m: 110.0
  height_range_m: [30.0, 330.0]
  buildings_per_block: [4, 8]
vehicle: {loop_blocks: [1, 1], loop_start_block: [1, 1], duration_s: 90.0, lane_offset_left_m: -3.0}
traffic: {n_buses: 12, n_cars: 30}
lidar: {n_beams: 64, vertical_fov_deg: [-24.9, 2.0], columns: 1024}
imu: {grade: consumer}
