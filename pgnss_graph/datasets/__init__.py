"""Sensor data adapters: ROS1/ROS2 bags (rosbags), PointCloud2 layouts, KITTI .bin, PCD."""
