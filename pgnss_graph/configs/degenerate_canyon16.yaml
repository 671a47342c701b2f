# Issue 18's sparse LiDAR: the built-in canyon's city (seed 7) seen by a 16-beam LiDAR (VLP-16:
# +-15 deg, 1800 columns) for two minutes. A degenerate-odometry test scenario: never used for
# tuning.
name: degenerate_canyon16
seed: 7
vehicle:
  stop_probability: 0.0
  duration_s: 120.0
lidar:
  n_beams: 16
  vertical_fov_deg: [-15.0, 15.0]
  columns: 1800
