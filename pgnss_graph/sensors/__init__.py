"""Sensor streams with their time base: the one IMU stream every estimator reads."""
