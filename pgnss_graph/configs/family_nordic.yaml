# Scenario family (issue 17), a test city never tuned on: Helsinki latitude (60 N; the
# constellations' northern gap), mid-rise perimeter blocks (15-40 m), wide streets, right-hand
# traffic, an HDL-32E-like LiDAR, an automotive IMU.
name: family_nordic
seed: 103
origin: {lat_deg: 60.1699, lon_deg: 24.9384, height_m: 20.0}
city:
  n_blocks_east: 4
  n_blocks_north: 4
  block_size_m: [80.0, 120.0]
  street_width_m: [18.0, 30.0]
  height_median_m: 24.0
  height_sigma_log: 0.25
  height_range_m: [15.0, 40.0]
  buildings_per_block: [3, 6]
  podium_height_m: [6.0, 12.0]
vehicle: {loop_blocks: [2, 1], loop_start_block: [1, 1], duration_s: 90.0, lane_offset_left_m: -3.0}
traffic: {n_buses: 4, n_cars: 10}
lidar: {n_beams: 32, vertical_fov_deg: [-30.0, 10.0], columns: 1024}
imu: {grade: automotive}
