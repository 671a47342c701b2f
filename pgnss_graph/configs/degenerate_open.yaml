# Issue 18's open area: the roads of open_sky.yaml (no building within 250 m) seen by a 16-beam
# LiDAR (VLP-16: +-15 deg, 1800 columns), few trees and little street furniture: the ground is
# nearly all the LiDAR sees, so odometry fixes height, roll and pitch but not the horizontal
# motion or the heading. A degenerate-odometry test scenario: never used for tuning.
name: degenerate_open
seed: 21
city:
  layout: open
  n_blocks_east: 4
  n_blocks_north: 3
  trees_per_100m: 0.5
  street_furniture_per_100m: 0.5
  parked_cars_per_100m: 0.5
vehicle:
  loop_blocks: [2, 1]
  loop_start_block: [1, 1]
  laps: 1
  stop_probability: 0.0
  duration_s: 120.0
traffic: {n_buses: 0, n_cars: 2}
lidar:
  n_beams: 16
  vertical_fov_deg: [-15.0, 15.0]
  columns: 1800
