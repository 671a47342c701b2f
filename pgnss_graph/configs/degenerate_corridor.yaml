# Issue 18's long featureless corridor: two 480 m long blocks 18 m apart with plain facades (no
# balconies, pilasters or floor bands), no trees, furniture or parked cars, seen by a 16-beam
# LiDAR. Between the walls and the road nothing fixes the motion along the street. A
# degenerate-odometry test scenario: never used for tuning.
name: degenerate_corridor
seed: 22
city:
  layout: grid
  n_blocks_east: 1
  n_blocks_north: 2
  block_size_m: [480.0, 480.0]
  street_width_m: [18.0, 18.0]
  height_median_m: 45.0
  height_sigma_log: 0.2
  height_range_m: [30.0, 70.0]
  buildings_per_block: [1, 1]
  facade_details_per_100m2: 0.0
  band_probability: 0.0
  pilaster_spacing_m: [400.0, 400.0]
  trees_per_100m: 0.0
  street_furniture_per_100m: 0.0
  parked_cars_per_100m: 0.0
vehicle:
  loop_blocks: [1, 1]
  loop_start_block: [0, 0]
  laps: 1
  stop_probability: 0.0
  duration_s: 120.0
traffic: {n_buses: 0, n_cars: 2}
lidar:
  n_beams: 16
  vertical_fov_deg: [-15.0, 15.0]
  columns: 1800
