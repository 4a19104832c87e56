"""Simulated environments: driving (highway-env) and the robot arm (pybullet)."""
