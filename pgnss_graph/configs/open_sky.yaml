# The same roads with no building near them: the open-sky reference (no NLOS).
name: open_sky
seed: 11
city:
  layout: open
  n_blocks_east: 5
  n_blocks_north: 4
vehicle:
  loop_blocks: [3, 2]
  loop_start_block: [1, 1]
  laps: 1
traffic: {n_buses: 0, n_cars: 4}
