# Issue 18: every method on the degenerate-odometry scenario degenerate_canyon16.yaml
name: degenerate_canyon16
dataset:
  kind: simulated
  scenario: degenerate_canyon16.yaml
