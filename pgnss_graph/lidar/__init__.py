"""LiDAR odometry (KISS-ICP) and the scan features whose geometry sets LiDAR covariances."""
