# Issue 18: every method on the degenerate-odometry scenario degenerate_open.yaml
name: degenerate_open
dataset:
  kind: simulated
  scenario: degenerate_open.yaml
