# Issue 18: every method on the degenerate-odometry scenario degenerate_corridor.yaml
name: degenerate_corridor
dataset:
  kind: simulated
  scenario: degenerate_corridor.yaml
