"""Simulated operator signals at the real sensors' rates and units: Verity PPG and IMU, LD6002 radar vitals."""
