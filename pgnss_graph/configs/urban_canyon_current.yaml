# The built-in urban canyon with the issue-14 physics (physics: current): signals by received power,
# street grades up to 8 %, an AHRS run on the IMU's own samples. Opt-in until the estimators hold on it.
# Everything else (city, drive, sensors, seed) is the built-in scenario's.
name: urban_canyon_current
physics: current
seed: 7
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
