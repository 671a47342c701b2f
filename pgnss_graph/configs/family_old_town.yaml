# Scenario family (issue 17), a test city never tuned on: a low-rise old town (Munich latitude)
# with narrow streets (8-12 m), small dense blocks, many trees, right-hand traffic, a VLP-16-like
# LiDAR at 20 Hz (16 beams, +-15 deg, 900 columns at that rate), a consumer IMU.
name: family_old_town
seed: 102
origin: {lat_deg: 48.1372, lon_deg: 11.5756, height_m: 520.0}
city:
  n_blocks_east: 5
  n_blocks_north: 4
  block_size_m: [35.0, 60.0]
  street_width_m: [8.0, 12.0]
  height_median_m: 16.0
  height_sigma_log: 0.3
  height_range_m: [9.0, 28.0]
  buildings_per_block: [4, 8]
  podium_height_m: [5.0, 8.0]
  trees_per_100m: 6.0
vehicle: {loop_blocks: [2, 2], loop_start_block: [1, 1], duration_s: 90.0, lane_offset_left_m: -2.0,
          max_speed_m_s: 8.0}
traffic: {n_buses: 2, n_cars: 10}
lidar: {rate_hz: 20.0, n_beams: 16, vertical_fov_deg: [-15.0, 15.0], columns: 900}
imu: {grade: consumer}
