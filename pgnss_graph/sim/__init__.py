"""The built-in urban-canyon simulator: true world, imperfect map, satellites, rover, LiDAR, IMU.

``simulate(load_scenario(path), out_dir)`` writes a data set in the real formats of DESIGN
section 12 (RINEX 3.04, ROS2 bag, GeoJSON, TUM/CSV truth).
"""
