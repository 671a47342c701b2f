# Kept-aside scenario: the built-in canyon drawn with seed 11. Never used while tuning or
# calibrating; the acceptance figures are re-measured on it (configs/run_heldout_canyon.yaml).
name: heldout_canyon_current
seed: 11
origin: {lat_deg: 22.2988, lon_deg: 114.1722, height_m: 5.0}
city:
  layout: grid
  n_blocks_east: 5
  n_blocks_north: 4
  block_size_m: [70.0, 110.0]
  street_width_m: [15.0, 30.0]
  height_median_m: 70.0
  height_range_m: [20.0, 200.0]
vehicle:
  loop_blocks: [3, 2]
  loop_start_block: [1, 1]
  laps: 2
gnss:
  start_gps_week: 2300
  start_tow_s: 200000.0
lidar: {rate_hz: 10.0, n_beams: 32, columns: 1024, max_range_m: 100.0}
imu: {rate_hz: 100.0, grade: automotive}
physics: current
