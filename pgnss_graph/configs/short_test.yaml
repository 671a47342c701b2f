# A 30-second drive through the canyon for tests.
name: short_test
seed: 3
city:
  layout: grid
  n_blocks_east: 3
  n_blocks_north: 3
vehicle:
  loop_blocks: [1, 1]
  loop_start_block: [1, 1]
  laps: 1
  start_wait_s: 3.0
  stop_probability: 0.0
  duration_s: 30.0
traffic: {n_buses: 3, n_cars: 3}
