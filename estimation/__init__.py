"""Occupancy mapping, relative-pose EKF, dataset readers, multi-view fusion, target tracking."""
