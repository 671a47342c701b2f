# Scenario family (issue 17), a test city never tuned on: supertall towers far above the
# LiDAR's reach (median 160 m, up to 420 m), narrow streets, dense blocks, heavy left-hand
# traffic, an Ouster OS1-64-like LiDAR (64 beams, +-22.5 deg, 1024 columns), a tactical IMU.
name: family_supertall
seed: 101
origin: {lat_deg: 22.2800, lon_deg: 114.1580, height_m: 5.0}
city:
  n_blocks_east: 4
  n_blocks_north: 3
  block_size_m: [60.0, 90.0]
  street_width_m: [12.0, 22.0]
  height_median_m: 160.0
  height_sigma_log: 0.45
  height_range_m: [60.0, 420.0]
  buildings_per_block: [3, 6]
vehicle: {loop_blocks: [2, 1], loop_start_block: [1, 1], duration_s: 90.0, lane_offset_left_m: 3.0}
traffic: {n_buses: 14, n_cars: 20}
lidar: {n_beams: 64, vertical_fov_deg: [-22.5, 22.5], columns: 1024}
imu: {grade: tactical}
